"""Observation assembly: state part x_t and goal part {x_hat_{t+k}}_{k in K} in one float32 row.

Everything continuous is in the root frame (see :mod:`frames`: origin at the robot root,
rotated by the root's rotation, or its heading with ``heading_only``). Rotations are written in
the 6D encoding (the first two columns of the rotation matrix, 3 + 3 floats). For goal ``k``
the reference frame is ``min(frame + k, length - 1)`` (clamped at the sequence end).
``observation_layout`` gives the (name, start, size) of every block; in short:

state: joint_pos (Dq), joint_vel (Dq), prev_action (A), keypoint_pos (Kr*3), root_height (1,
world z of the root [m]), gravity (3, unit world -z in the root frame), root_lin_vel (3),
root_ang_vel (3), obj_pos (3), obj_rot (6), obj_lin_vel (3), obj_ang_vel (3), surf_vec (P*3,
D_t at the P surface query points: the Kr keypoints first, so the mapping's robot indices
address both, then any further points, e.g. every hand body's joint frame), contact (B, C_t).

goal j (prefix ``goal{j}/``, horizon K[j]): kp_delta (Mk*3, M(J_hat) - M(J)), wrist_rot_delta (6,
reference wrist (aligned) relative to the robot root), obj_pos_delta (3), obj_rot_delta (6,
q_hat q^-1 conjugated into the root frame), surf_delta (Mk*3, M(D_hat) - M(D)), contact_delta
(Mc, C_hat - C over the contact pairs), ref_keypoints (Kh*3, reference keypoints relative to the
robot root), ref_wrist_rot (6), ref_obj_pos (3), ref_obj_rot (6), ref_manip (1).
"""

from __future__ import annotations

from collections.abc import Sequence

import warp as wp

from .checks import KernelArgumentError, check_array, common_device
from .frames import canonical_rotation
from .quat import rot6d_col0, rot6d_col1
from .reference import KeypointMap, ReferenceArrays

wp.set_module_options({"enable_backward": False})

__all__ = ["observation_layout", "obs_dim", "build_observations"]


def _state_blocks(dof_count, action_count, keypoint_count, body_count, surface_point_count):
    return [("joint_pos", dof_count), ("joint_vel", dof_count), ("prev_action", action_count),
            ("keypoint_pos", 3 * keypoint_count), ("root_height", 1), ("gravity", 3), ("root_lin_vel", 3),
            ("root_ang_vel", 3), ("obj_pos", 3), ("obj_rot", 6), ("obj_lin_vel", 3), ("obj_ang_vel", 3),
            ("surf_vec", 3 * surface_point_count), ("contact", body_count)]


def _goal_blocks(mapped_count, contact_pair_count, ref_keypoint_count):
    return [("kp_delta", 3 * mapped_count), ("wrist_rot_delta", 6), ("obj_pos_delta", 3), ("obj_rot_delta", 6),
            ("surf_delta", 3 * mapped_count), ("contact_delta", contact_pair_count),
            ("ref_keypoints", 3 * ref_keypoint_count), ("ref_wrist_rot", 6), ("ref_obj_pos", 3),
            ("ref_obj_rot", 6), ("ref_manip", 1)]


def observation_layout(dof_count: int, action_count: int, keypoint_count: int, body_count: int, mapped_count: int,
                       contact_pair_count: int, ref_keypoint_count: int, horizons: Sequence[int], *,
                       surface_point_count: int) -> list[tuple[str, int, int]]:
    """``[(name, start, size), ...]`` of the observation row, in order (see module docstring).

    Args: Dq hand DoFs, A action dims, Kr robot keypoints, B contact bodies, Mk mapped keypoint
    pairs, Mc contact pairs, Kh reference keypoints, horizons K (frames ahead, e.g. (1, 2, 4, 8)),
    P surface query points of D (``surface_point_count`` >= Kr: the keypoints come first).
    """
    counts = (dof_count, action_count, keypoint_count, body_count, mapped_count, contact_pair_count,
              ref_keypoint_count, surface_point_count)
    if any(int(c) < 0 for c in counts) or not len(horizons) or any(int(k) < 0 for k in horizons):
        raise KernelArgumentError(f"observation_layout: counts must be >= 0 and horizons non-empty, got "
                                  f"{counts}, horizons {tuple(horizons)}")
    if surface_point_count < keypoint_count:
        raise KernelArgumentError(f"observation_layout: surface_point_count {surface_point_count} < keypoint_count "
                                  f"{keypoint_count} (D starts with the keypoints)")
    out, o = [], 0
    for name, size in _state_blocks(dof_count, action_count, keypoint_count, body_count, surface_point_count):
        out.append((name, o, size))
        o += size
    for j in range(len(horizons)):
        for name, size in _goal_blocks(mapped_count, contact_pair_count, ref_keypoint_count):
            out.append((f"goal{j}/{name}", o, size))
            o += size
    return out


def obs_dim(*args, **kwargs) -> int:
    """Length of the observation row; same arguments as :func:`observation_layout`."""
    _, start, size = observation_layout(*args, **kwargs)[-1]
    return start + size


@wp.func
def _put3(obs: wp.array(dtype=float, ndim=2), w: int, o: int, v: wp.vec3) -> int:
    obs[w, o] = v[0]
    obs[w, o + 1] = v[1]
    obs[w, o + 2] = v[2]
    return o + 3


@wp.func
def _put6(obs: wp.array(dtype=float, ndim=2), w: int, o: int, q: wp.quat) -> int:
    o = _put3(obs, w, o, rot6d_col0(q))
    return _put3(obs, w, o, rot6d_col1(q))


@wp.func
def _delta_rot(q_target: wp.quat, q_cur: wp.quat, r: wp.quat) -> wp.quat:
    # world-frame rotation taking q_cur to q_target, expressed in the canonical frame r
    return wp.mul(wp.mul(wp.quat_inverse(r), wp.mul(q_target, wp.quat_inverse(q_cur))), r)


@wp.kernel
def _observation_kernel(
    joint_q: wp.array(dtype=float, ndim=2),
    joint_qd: wp.array(dtype=float, ndim=2),
    prev_action: wp.array(dtype=float, ndim=2),
    kp_pos: wp.array(dtype=wp.vec3, ndim=2),
    root_pose: wp.array(dtype=wp.transform),
    root_vel: wp.array(dtype=wp.spatial_vector),
    obj_pose: wp.array(dtype=wp.transform),
    obj_vel: wp.array(dtype=wp.spatial_vector),
    surf_vec: wp.array(dtype=wp.vec3, ndim=2),
    contact: wp.array(dtype=float, ndim=2),
    seq: wp.array(dtype=wp.int32),
    frame: wp.array(dtype=wp.int32),
    ref_kp: wp.array(dtype=wp.vec3, ndim=3),
    ref_wrist_rot: wp.array(dtype=wp.quat, ndim=2),
    ref_obj_pose: wp.array(dtype=wp.transform, ndim=2),
    ref_surf_vec: wp.array(dtype=wp.vec3, ndim=3),
    ref_contact: wp.array(dtype=float, ndim=3),
    ref_manip: wp.array(dtype=wp.int32, ndim=2),
    ref_length: wp.array(dtype=wp.int32),
    map_robot: wp.array(dtype=wp.int32),
    map_ref: wp.array(dtype=wp.int32),
    map_contact_robot: wp.array(dtype=wp.int32),
    map_contact_ref: wp.array(dtype=wp.int32),
    wrist_align: wp.quat,
    horizons: wp.array(dtype=wp.int32),
    state_dim: int,
    goal_dim: int,
    heading_only: int,
    # outputs
    obs: wp.array(dtype=float, ndim=2),
):
    """One thread = (world w, block b): b = 0 writes the state part ``obs[w, 0:state_dim]``;
    b = j + 1 writes goal j, ``obs[w, state_dim + j*goal_dim : state_dim + (j+1)*goal_dim]``."""
    w, b = wp.tid()
    X = root_pose[w]
    t_root = wp.transform_get_translation(X)
    q_root = wp.transform_get_rotation(X)
    r = canonical_rotation(q_root, heading_only)
    Xo = obj_pose[w]
    p_obj = wp.transform_get_translation(Xo)
    q_obj = wp.transform_get_rotation(Xo)

    if b == 0:
        o = int(0)
        for j in range(joint_q.shape[1]):
            obs[w, o] = joint_q[w, j]
            o += 1
        for j in range(joint_qd.shape[1]):
            obs[w, o] = joint_qd[w, j]
            o += 1
        for j in range(prev_action.shape[1]):
            obs[w, o] = prev_action[w, j]
            o += 1
        for k in range(kp_pos.shape[1]):
            o = _put3(obs, w, o, wp.quat_rotate_inv(r, kp_pos[w, k] - t_root))
        obs[w, o] = t_root[2]
        o += 1
        o = _put3(obs, w, o, wp.quat_rotate_inv(r, wp.vec3(0.0, 0.0, -1.0)))
        v = root_vel[w]
        o = _put3(obs, w, o, wp.quat_rotate_inv(r, wp.vec3(v[0], v[1], v[2])))
        o = _put3(obs, w, o, wp.quat_rotate_inv(r, wp.vec3(v[3], v[4], v[5])))
        o = _put3(obs, w, o, wp.quat_rotate_inv(r, p_obj - t_root))
        o = _put6(obs, w, o, wp.mul(wp.quat_inverse(r), q_obj))
        vo = obj_vel[w]
        o = _put3(obs, w, o, wp.quat_rotate_inv(r, wp.vec3(vo[0], vo[1], vo[2])))
        o = _put3(obs, w, o, wp.quat_rotate_inv(r, wp.vec3(vo[3], vo[4], vo[5])))
        for k in range(surf_vec.shape[1]):
            o = _put3(obs, w, o, wp.quat_rotate_inv(r, surf_vec[w, k]))
        for k in range(contact.shape[1]):
            obs[w, o] = contact[w, k]
            o += 1
        return

    j = b - 1
    s = seq[w]
    f = wp.clamp(frame[w] + horizons[j], 0, ref_length[s] - 1)
    o = state_dim + j * goal_dim
    for m in range(map_robot.shape[0]):
        o = _put3(obs, w, o, wp.quat_rotate_inv(r, ref_kp[s, f, map_ref[m]] - kp_pos[w, map_robot[m]]))
    q_target = wp.mul(ref_wrist_rot[s, f], wrist_align)
    o = _put6(obs, w, o, _delta_rot(q_target, q_root, r))
    Xh = ref_obj_pose[s, f]
    p_hat = wp.transform_get_translation(Xh)
    q_hat = wp.transform_get_rotation(Xh)
    o = _put3(obs, w, o, wp.quat_rotate_inv(r, p_hat - p_obj))
    o = _put6(obs, w, o, _delta_rot(q_hat, q_obj, r))
    for m in range(map_robot.shape[0]):
        o = _put3(obs, w, o, wp.quat_rotate_inv(r, ref_surf_vec[s, f, map_ref[m]] - surf_vec[w, map_robot[m]]))
    for m in range(map_contact_robot.shape[0]):
        obs[w, o] = ref_contact[s, f, map_contact_ref[m]] - contact[w, map_contact_robot[m]]
        o += 1
    for k in range(ref_kp.shape[2]):
        o = _put3(obs, w, o, wp.quat_rotate_inv(r, ref_kp[s, f, k] - t_root))
    o = _put6(obs, w, o, wp.mul(wp.quat_inverse(r), q_target))
    o = _put3(obs, w, o, wp.quat_rotate_inv(r, p_hat - t_root))
    o = _put6(obs, w, o, wp.mul(wp.quat_inverse(r), q_hat))
    obs[w, o] = float(ref_manip[s, f])


def build_observations(
    joint_q: wp.array,
    joint_qd: wp.array,
    prev_action: wp.array,
    kp_pos: wp.array,
    root_pose: wp.array,
    root_vel: wp.array,
    obj_pose: wp.array,
    obj_vel: wp.array,
    surf_vec: wp.array,
    contact: wp.array,
    seq: wp.array,
    frame: wp.array,
    ref: ReferenceArrays,
    kmap: KeypointMap,
    horizons: wp.array,
    obs: wp.array,
    heading_only: bool = False,
) -> None:
    """Assemble the observation rows of ``N`` worlds (one launch of N x (1 + H) threads).

    Args:
        joint_q, joint_qd: (N, Dq) float32 hand joint positions [rad or m] and velocities.
        prev_action: (N, A) float32 last PD targets (A may be 0).
        kp_pos: (N, Kr) vec3 robot keypoints [m, world].
        root_pose: (N,) transform; root_vel: (N,) spatial_vector (linear [m/s] first, then angular
            [rad/s], world frame: Newton's ``body_qd`` convention).
        obj_pose: (N,) transform; obj_vel: (N,) spatial_vector, same convention.
        surf_vec: (N, P) vec3 robot D [m, world] at P >= Kr query points, the Kr keypoints first
            (``kmap.robot`` indexes both); contact: (N, B) float32 robot C.
        seq, frame: (N,) int32 reference sequence and current frame.
        ref: reference arrays; kmap: the mapping M.
        horizons: (H,) int32 frames ahead of each goal block (the same list as the layout's).
        obs: output (N, obs_dim) float32, layout :func:`observation_layout`.
        heading_only: canonicalize by the root's heading only (default: full rotation).
    """
    check_array("joint_q", joint_q, wp.float32, (None, None))
    n, dq = joint_q.shape
    check_array("prev_action", prev_action, wp.float32, (n, None))
    check_array("kp_pos", kp_pos, wp.vec3, (n, None))
    check_array("contact", contact, wp.float32, (n, None))
    check_array("horizons", horizons, wp.int32, (None,))
    ref.validate()
    kmap.check_shapes()
    _, _, kh = ref.shape
    kr, bc, mk, mc, h = kp_pos.shape[1], contact.shape[1], kmap.robot.shape[0], kmap.contact_robot.shape[0], \
        horizons.shape[0]
    check_array("surf_vec", surf_vec, wp.vec3, (n, None))
    p = surf_vec.shape[1]
    if p < kr:
        raise KernelArgumentError(f"surf_vec: {p} points, fewer than the {kr} keypoints (D starts with the keypoints)")
    state_dim = sum(size for _, size in _state_blocks(dq, prev_action.shape[1], kr, bc, p))
    goal_dim = sum(size for _, size in _goal_blocks(mk, mc, kh))
    dev = common_device(joint_q=joint_q, joint_qd=joint_qd, prev_action=prev_action, kp_pos=kp_pos,
                        root_pose=root_pose, root_vel=root_vel, obj_pose=obj_pose, obj_vel=obj_vel,
                        surf_vec=surf_vec, contact=contact, seq=seq, frame=frame, ref=ref.keypoints,
                        kmap=kmap.robot, horizons=horizons, obs=obs)
    check_array("joint_qd", joint_qd, wp.float32, (n, dq))
    check_array("root_pose", root_pose, wp.transform, (n,))
    check_array("root_vel", root_vel, wp.spatial_vector, (n,))
    check_array("obj_pose", obj_pose, wp.transform, (n,))
    check_array("obj_vel", obj_vel, wp.spatial_vector, (n,))
    check_array("seq", seq, wp.int32, (n,))
    check_array("frame", frame, wp.int32, (n,))
    check_array("obs", obs, wp.float32, (n, state_dim + h * goal_dim))
    wp.launch(_observation_kernel, dim=(n, 1 + h), device=dev,
              inputs=[joint_q, joint_qd, prev_action, kp_pos, root_pose, root_vel, obj_pose, obj_vel, surf_vec,
                      contact, seq, frame, ref.keypoints, ref.wrist_rot, ref.obj_pose, ref.surf_vec, ref.contact,
                      ref.manip, ref.length, kmap.robot, kmap.ref, kmap.contact_robot, kmap.contact_ref,
                      kmap.align_quat, horizons, state_dim, goal_dim, int(bool(heading_only))],
              outputs=[obs])
