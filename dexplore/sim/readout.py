"""Warp kernels that refresh the per-world read-out arrays after the substeps: poses,
joint states, keypoints, hand-object contacts and the divergence flag. None reads the host.
"""

from __future__ import annotations

import warp as wp


@wp.kernel(enable_backward=False)
def check_divergence(
    joint_q: wp.array[float],  # state.joint_q, world-major, nq per world
    joint_qd: wp.array[float],  # state.joint_qd, world-major, nqd per world
    default_q: wp.array[float],  # model.joint_q (defaults)
    nq: int,
    nqd: int,
    wrist_q: int,  # first wrist coordinate (hinges at +3..+5 may wind: looser bound)
    max_abs_q: float,
    max_abs_qd: float,
    # outputs
    diverged: wp.array[wp.int32],  # (N,) sticky until reset
    qacc_warmstart: wp.array2d[float],  # MuJoCo warm start (N, nv)
):
    """One thread = one world: flag NaN/Inf or |q| > max_abs_q or |qd| > max_abs_qd; a flagged
    world is parked at the default coordinates with zero velocity and no warm start, so its
    garbage cannot reach the shared contact pool while it waits for its reset."""
    w = wp.tid()
    bad = diverged[w] != 0
    for i in range(nq):
        x = joint_q[w * nq + i]
        bound = max_abs_q
        if i >= wrist_q + 3 and i < wrist_q + 6:
            bound = 100.0 * max_abs_q
        if not wp.isfinite(x) or wp.abs(x) > bound:
            bad = True
    for i in range(nqd):
        v = joint_qd[w * nqd + i]
        if not wp.isfinite(v) or wp.abs(v) > max_abs_qd:
            bad = True
    if bad:
        diverged[w] = 1
        for i in range(nq):
            joint_q[w * nq + i] = default_q[w * nq + i]
        for i in range(nqd):
            joint_qd[w * nqd + i] = 0.0
        for i in range(qacc_warmstart.shape[1]):
            qacc_warmstart[w, i] = 0.0


@wp.kernel(enable_backward=False)
def world_mask_to_articulations(
    world_flag: wp.array[wp.int32],  # (N,)
    articulation_world: wp.array[wp.int32],  # model.articulation_world
    # outputs
    articulation_mask: wp.array[wp.bool],  # (articulation_count,)
):
    """One thread = one articulation: selected iff its world's flag is nonzero."""
    a = wp.tid()
    w = articulation_world[a]
    articulation_mask[a] = w >= 0 and world_flag[w] != 0


@wp.kernel(enable_backward=False)
def world_mask_to_solver_mask(
    world_flag: wp.array[wp.int32],  # (N,)
    # outputs
    solver_mask: wp.array[wp.bool],  # (N + 1,): last entry (global world -1) stays False
):
    """One thread = one world: copy the flag into SolverMuJoCo.reset's (N + 1) bool mask."""
    w = wp.tid()
    solver_mask[w] = world_flag[w] != 0


@wp.kernel(enable_backward=False)
def read_world_state(
    body_q: wp.array[wp.transform],  # state.body_q, world-major
    body_qd: wp.array[wp.spatial_vector],  # state.body_qd (v_com_world, omega_world)
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
    nb: int,
    nq: int,
    nqd: int,
    root_body: int,
    object_body: int,
    finger_q: wp.array[wp.int32],  # (J,) local coordinate = local DOF of finger joints
    # outputs
    wrist_pose: wp.array2d[float],  # (N, 7) pos [m], quat xyzw
    object_pose: wp.array2d[float],  # (N, 7)
    object_vel: wp.array2d[float],  # (N, 6) linear of COM [m/s], angular [rad/s], world
    hand_q: wp.array2d[float],  # (N, J) [rad]
    hand_qd: wp.array2d[float],  # (N, J) [rad/s]
):
    """One thread = one world: copy wrist/object poses, object twist and finger joints."""
    w = wp.tid()
    xw = body_q[w * nb + root_body]
    xo = body_q[w * nb + object_body]
    vo = body_qd[w * nb + object_body]
    for i in range(3):
        wrist_pose[w, i] = xw.p[i]
        object_pose[w, i] = xo.p[i]
    for i in range(4):
        wrist_pose[w, 3 + i] = xw.q[i]
        object_pose[w, 3 + i] = xo.q[i]
    for i in range(6):
        object_vel[w, i] = vo[i]
    for j in range(finger_q.shape[0]):
        hand_q[w, j] = joint_q[w * nq + finger_q[j]]
        hand_qd[w, j] = joint_qd[w * nqd + finger_q[j]]


@wp.kernel(enable_backward=False)
def read_keypoints(
    body_q: wp.array[wp.transform],
    nb: int,
    kp_body: wp.array[wp.int32],  # (K,) local body index
    kp_offset: wp.array[wp.vec3],  # (K,) offset in the body frame [m]
    # outputs
    keypoints: wp.array2d[wp.vec3],  # (N, K) world positions [m]
):
    """One thread = one (world, keypoint): body pose * offset."""
    w, k = wp.tid()
    keypoints[w, k] = wp.transform_point(body_q[w * nb + kp_body[k]], kp_offset[k])


@wp.kernel(enable_backward=False)
def read_body_poses(
    body_q: wp.array[wp.transform],
    nb: int,
    bodies: wp.array[wp.int32],  # (B,) local body index
    # outputs
    body_pose: wp.array3d[float],  # (N, B, 7)
):
    """One thread = one (world, contact body): copy its pose (pos, quat xyzw)."""
    w, b = wp.tid()
    x = body_q[w * nb + bodies[b]]
    for i in range(3):
        body_pose[w, b, i] = x.p[i]
    for i in range(4):
        body_pose[w, b, 3 + i] = x.q[i]


@wp.kernel(enable_backward=False)
def read_contacts(
    nacon: wp.array[int],  # mjw_data.nacon (1,)
    contact_geom: wp.array[wp.vec2i],  # mjw_data.contact.geom (naconmax,)
    contact_dist: wp.array[float],  # (naconmax,) [m], negative = penetration
    contact_world: wp.array[int],  # (naconmax,)
    geom_to_shape: wp.array2d[wp.int32],  # solver.mjc_geom_to_newton_shape (N, ngeom)
    shape_body: wp.array[wp.int32],  # model.shape_body (global body index, -1 static)
    nb: int,
    object_body: int,
    body_slot: wp.array[wp.int32],  # (nb,) contact-body slot of each local body, -1 if none
    max_dist: float,
    # outputs
    contacts: wp.array2d[wp.int32],  # (N, B), zeroed before this launch
):
    """One thread = one MuJoCo contact slot: if live, between the object and a contact body
    of the same world, and within max_dist, set contacts[world, slot] = 1."""
    c = wp.tid()
    if c >= nacon[0]:
        return
    if contact_dist[c] > max_dist:
        return
    w = contact_world[c]
    g = contact_geom[c]
    if g[0] < 0 or g[1] < 0:
        return
    s0 = geom_to_shape[w, g[0]]
    s1 = geom_to_shape[w, g[1]]
    if s0 < 0 or s1 < 0:
        return
    b0 = shape_body[s0]
    b1 = shape_body[s1]
    if b0 < 0 or b1 < 0:
        return
    l0 = b0 - w * nb
    l1 = b1 - w * nb
    other = -1
    if l0 == object_body:
        other = l1
    elif l1 == object_body:
        other = l0
    if other < 0 or other >= nb:
        return
    slot = body_slot[other]
    if slot >= 0:
        contacts[w, slot] = 1
