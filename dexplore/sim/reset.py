"""Warp kernels of a reset: the new state of the masked worlds (the env's resets), the other
worlds' geoms moved out of the collision pass that follows, and their contact read-out kept."""

from __future__ import annotations

import warp as wp

from .control import wrist_hinge_angles
from .wrist_velocity import omega_to_hinge_rates


@wp.kernel(enable_backward=False)
def write_reset_state(
    mask: wp.array[wp.int32],  # (N,) 1 = reset
    wrist_pose: wp.array2d[float],  # (N, 7) pos + quat xyzw (world)
    finger_q: wp.array2d[float],  # (N, J) [rad]
    finger_qd: wp.array2d[float],  # (N, J) [rad/s], read iff has_fqd
    object_pose: wp.array2d[float],  # (N, 7)
    object_vel: wp.array2d[float],  # (N, 6) COM linear + angular, world; read iff has_ov
    wrist_vel: wp.array2d[float],  # (N, 6) palm origin linear + angular, world; read iff has_wv
    has_fqd: int,
    has_ov: int,
    has_wv: int,
    nq: int,
    nqd: int,
    wrist_q: int,
    wrist_X_p: wp.transform,
    finger_idx: wp.array[wp.int32],  # (J,) local coordinate (= DOF) of each finger joint
    object_q: int,  # first local coordinate of the object's free joint
    object_dof: int,
    # outputs
    joint_q: wp.array[float],  # state.joint_q
    joint_qd: wp.array[float],  # state.joint_qd
    joint_target_q: wp.array[float],  # control.joint_target_q
    diverged: wp.array[wp.int32],  # (N,)
):
    """One thread = one world: if masked, write wrist coordinates (from the pose) and rates (from
    the palm twist, `dexplore.sim.wrist_velocity`), finger and object coordinates and velocities,
    set the hand's PD targets to the new coordinates and clear the divergence flag. Unmasked
    worlds are not touched."""
    w = wp.tid()
    if mask[w] == 0:
        return
    q0 = w * nq
    d0 = w * nqd
    p = wp.vec3(wrist_pose[w, 0], wrist_pose[w, 1], wrist_pose[w, 2])
    r = wp.normalize(wp.quat(wrist_pose[w, 3], wrist_pose[w, 4], wrist_pose[w, 5], wrist_pose[w, 6]))
    lin = wp.transform_point(wp.transform_inverse(wrist_X_p), p)
    ang = wrist_hinge_angles(wp.transform_get_rotation(wrist_X_p), r, wp.vec3(0.0))
    for i in range(3):
        joint_q[q0 + wrist_q + i] = lin[i]
        joint_q[q0 + wrist_q + 3 + i] = ang[i]
    q_p = wp.transform_get_rotation(wrist_X_p)
    v_lin = wp.vec3(0.0)
    om = wp.vec3(0.0)
    if has_wv != 0:
        v_lin = wp.quat_rotate_inv(q_p, wp.vec3(wrist_vel[w, 0], wrist_vel[w, 1], wrist_vel[w, 2]))
        om = wp.quat_rotate_inv(q_p, wp.vec3(wrist_vel[w, 3], wrist_vel[w, 4], wrist_vel[w, 5]))
    rates = omega_to_hinge_rates(ang[0], ang[1], om)
    for i in range(3):
        joint_qd[d0 + wrist_q + i] = v_lin[i]
        joint_qd[d0 + wrist_q + 3 + i] = rates[i]
    for i in range(6):
        joint_target_q[q0 + wrist_q + i] = joint_q[q0 + wrist_q + i]
    for j in range(finger_idx.shape[0]):
        k = finger_idx[j]
        joint_q[q0 + k] = finger_q[w, j]
        joint_target_q[q0 + k] = finger_q[w, j]
        v = float(0.0)
        if has_fqd != 0:
            v = finger_qd[w, j]
        joint_qd[d0 + k] = v
    qo = wp.normalize(wp.quat(object_pose[w, 3], object_pose[w, 4], object_pose[w, 5], object_pose[w, 6]))
    for i in range(3):
        joint_q[q0 + object_q + i] = object_pose[w, i]
    for i in range(4):
        joint_q[q0 + object_q + 3 + i] = qo[i]
    for i in range(6):
        v = float(0.0)
        if has_ov != 0:
            v = object_vel[w, i]
        joint_qd[d0 + object_dof + i] = v
    diverged[w] = 0


@wp.kernel(enable_backward=False)
def keep_unmasked_rows(mask: wp.array(dtype=wp.int32), kept: wp.array(dtype=float, ndim=2),
                       # outputs
                       out: wp.array(dtype=float, ndim=2)):
    """One thread = (world, column): ``out[w, j] = kept[w, j]`` where ``mask[w] == 0``; masked
    worlds keep what ``out`` holds."""
    w, j = wp.tid()
    if mask[w] == 0:
        out[w, j] = kept[w, j]


@wp.kernel(enable_backward=False)
def park_unmasked_geoms(mask: wp.array[wp.int32], geom_moves: wp.array[wp.int32], park_z0: float,
                        park_spacing: float,
                        # outputs
                        geom_xpos: wp.array2d[wp.vec3]):
    """One thread = (world, geom) of MuJoCo Warp's data (``geom_xpos`` (N, G) [m]): where
    ``mask[w] == 0`` and the geom is one MuJoCo Warp's kinematics rewrites (``geom_moves[g]``,
    `HandObjectWorld`'s build marks them), puts it at ``(0, 0, park_z0 + park_spacing * g)``. With
    ``park_spacing`` above twice the largest bounding radius plus margins and ``park_z0`` beyond
    the static geoms, no broad-phase test pairs a moved geom with anything, so a collision pass
    finds contacts in the masked worlds only. Static geoms (welded to the world body, positions
    computed once at build) are left alone; the next kinematics rewrites every moved one."""
    w, g = wp.tid()
    if mask[w] == 0 and geom_moves[g] != 0:
        geom_xpos[w, g] = wp.vec3(0.0, 0.0, park_z0 + park_spacing * float(g))
