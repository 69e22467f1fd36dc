"""The fused reward kernel: one thread per world computes every term, the errors and the total.

Term ``t`` is ``exp(-s_t * lambda_t * x_t)`` with ``x_t`` a squared error (or mean square), and the
total is ``reward = sum_t weight_t * term_t`` (weight 0 switches a term off; it is still written to
``reward_terms`` for logging). Term order: :data:`REWARD_TERMS`.

- ``hand_keypoints`` (R_J): ``x = e_J^2``, ``e_J`` = RMS over the mapped pairs of
  ``|ref_kp[map.ref] - kp[map.robot]|`` [m], world frame.
- ``hand_rotation`` (R_R^h): ``x = e_Rh^2``, ``e_Rh`` = geodesic angle [rad] between the robot root
  rotation and ``ref.wrist_rot * map.wrist_align`` (the MANO wrist rotation carried into the robot
  root frame by the hand's fixed alignment). Only the wrist/root rotation is compared: robot and
  MANO finger joints do not correspond one to one; finger pose is tracked through R_J.
- ``object_position`` (R_p^o): ``x = e_p^2``, ``e_p`` = |p_obj - p_obj_hat| [m].
- ``object_rotation`` (R_R^o): ``x = e_Ro^2``, ``e_Ro`` = geodesic angle [rad].
- ``surface_vectors`` (R_D): ``x = e_D^2``, ``e_D`` = RMS over mapped pairs of
  ``|D_hat[map.ref] - D[map.robot]|`` [m], both world-frame vectors. D_hat exists only at the
  reference (MANO) keypoints, so the term compares the pairs of the mapping M, as the goal's
  ``M(D_hat) - M(D)`` does; robot D at further points (every hand body) feeds the observation only.
- ``contacts`` (R_C): ``x`` = mean over contact pairs of ``(C_hat - C)^2`` (fraction mismatched).
- ``action_rate``: ``x`` = mean over action dims of ``(a_t - a_{t-1})^2``.
- ``joint_velocity``: ``x`` = mean over DoFs of ``qd^2`` [rad^2/s^2].
- ``joint_acceleration``: ``x`` = mean over DoFs of ``((qd_t - qd_{t-1}) / dt)^2``.

Distance scaling s_t (the paper scales the lambdas, i.e. inside the exponent): with
``D_min`` = min over all reference keypoints of ``max(ref.surf_dist, 0)`` at the world's current
reference frame, the kinematic weight is ``w = min(1, D_min / dist_scale)`` (dist_scale = 0.20 m)
and applies to ``hand_keypoints`` and ``hand_rotation``: far from the object the hand must follow
the human, near it the tracking is relaxed. ``weight_floor`` (default 0, the paper's) bounds it
from below, ``w = max(weight_floor, min(1, D_min / dist_scale))``; 1 gives a uniform weight.
The energy terms use ``w_E = energy_floor / max(w, energy_floor)`` ("inversely proportional":
``w_E ∝ 1/w`` clamped to [energy_floor, 1]; 1 near the object, ``energy_floor`` far away). Object, D and C terms use s = 1. Energy terms are thus rewards in (0, 1], not negative
penalties; they pay most for smooth motion near the object.

``errors[w]`` = (e_J [m], e_p [m], e_Ro [rad], e_D [m], contact mismatches [count]): the inputs of
the termination kernel (:data:`ERROR_TERMS`).
"""

from __future__ import annotations

import warp as wp

from .checks import KernelArgumentError, check_array, common_device
from .quat import quat_geodesic
from .reference import KeypointMap, ReferenceArrays

wp.set_module_options({"enable_backward": False})

__all__ = ["REWARD_TERMS", "ERROR_TERMS", "compute_rewards"]

REWARD_TERMS = (
    "hand_keypoints",
    "hand_rotation",
    "object_position",
    "object_rotation",
    "surface_vectors",
    "contacts",
    "action_rate",
    "joint_velocity",
    "joint_acceleration",
)
"""Column order of ``reward_terms`` and of the ``weights`` / ``lambdas`` arrays."""

ERROR_TERMS = ("keypoints", "object_position", "object_rotation", "surface_vectors", "contact_mismatch")
"""Column order of ``errors``: [m], [m], [rad], [m], number of mismatched contact pairs."""

_vec9 = wp.types.vector(length=len(REWARD_TERMS), dtype=wp.float32)


@wp.func
def _frame_of(seq: int, frame: int, length: wp.array(dtype=wp.int32)) -> int:
    return wp.clamp(frame, 0, length[seq] - 1)


@wp.kernel
def _reward_kernel(
    seq: wp.array(dtype=wp.int32),
    frame: wp.array(dtype=wp.int32),
    kp_pos: wp.array(dtype=wp.vec3, ndim=2),
    root_pose: wp.array(dtype=wp.transform),
    obj_pose: wp.array(dtype=wp.transform),
    surf_vec: wp.array(dtype=wp.vec3, ndim=2),
    contact: wp.array(dtype=float, ndim=2),
    action: wp.array(dtype=float, ndim=2),
    prev_action: wp.array(dtype=float, ndim=2),
    joint_qd: wp.array(dtype=float, ndim=2),
    prev_joint_qd: wp.array(dtype=float, ndim=2),
    dt: float,
    ref_kp: wp.array(dtype=wp.vec3, ndim=3),
    ref_wrist_rot: wp.array(dtype=wp.quat, ndim=2),
    ref_obj_pose: wp.array(dtype=wp.transform, ndim=2),
    ref_surf_vec: wp.array(dtype=wp.vec3, ndim=3),
    ref_surf_dist: wp.array(dtype=float, ndim=3),
    ref_contact: wp.array(dtype=float, ndim=3),
    ref_length: wp.array(dtype=wp.int32),
    map_robot: wp.array(dtype=wp.int32),
    map_ref: wp.array(dtype=wp.int32),
    map_contact_robot: wp.array(dtype=wp.int32),
    map_contact_ref: wp.array(dtype=wp.int32),
    wrist_align: wp.quat,
    weights: wp.array(dtype=float),
    lambdas: wp.array(dtype=float),
    dist_scale: float,
    energy_floor: float,
    weight_floor: float,
    # outputs
    reward_terms: wp.array(dtype=float, ndim=2),
    reward: wp.array(dtype=float),
    errors: wp.array(dtype=float, ndim=2),
):
    """One thread = one world ``w`` at reference (seq[w], frame[w] clamped to the sequence):
    reads that world's robot row and the reference frame; writes ``reward_terms[w, :]`` (T,),
    ``reward[w]`` and ``errors[w, :]`` (5,)."""
    w = wp.tid()
    s = seq[w]
    f = _frame_of(s, frame[w], ref_length)

    # kinematic weight from the reference hand's distance to the object
    d_min = float(1.0e10)
    for k in range(ref_surf_dist.shape[2]):
        d_min = wp.min(d_min, wp.max(ref_surf_dist[s, f, k], 0.0))
    w_kin = wp.max(weight_floor, wp.min(1.0, d_min / dist_scale))
    w_energy = energy_floor / wp.max(w_kin, energy_floor)

    nm = map_robot.shape[0]
    sq_j = float(0.0)
    sq_d = float(0.0)
    for m in range(nm):
        i_r = map_robot[m]
        i_h = map_ref[m]
        sq_j += wp.length_sq(ref_kp[s, f, i_h] - kp_pos[w, i_r])
        sq_d += wp.length_sq(ref_surf_vec[s, f, i_h] - surf_vec[w, i_r])
    inv_m = 1.0 / float(wp.max(nm, 1))
    e_j2 = sq_j * inv_m
    e_d2 = sq_d * inv_m

    q_target = wp.mul(ref_wrist_rot[s, f], wrist_align)
    e_rh = quat_geodesic(wp.transform_get_rotation(root_pose[w]), q_target)

    X = obj_pose[w]
    X_hat = ref_obj_pose[s, f]
    e_p = wp.length(wp.transform_get_translation(X) - wp.transform_get_translation(X_hat))
    e_ro = quat_geodesic(wp.transform_get_rotation(X), wp.transform_get_rotation(X_hat))

    nc = map_contact_robot.shape[0]
    sq_c = float(0.0)
    mismatch = float(0.0)
    for m in range(nc):
        dc = ref_contact[s, f, map_contact_ref[m]] - contact[w, map_contact_robot[m]]
        sq_c += dc * dc
        if wp.abs(dc) > 0.5:
            mismatch += 1.0
    e_c2 = sq_c / float(wp.max(nc, 1))

    na = action.shape[1]
    sq_a = float(0.0)
    for a in range(na):
        da = action[w, a] - prev_action[w, a]
        sq_a += da * da
    x_a = sq_a / float(wp.max(na, 1))

    nq = joint_qd.shape[1]
    sq_v = float(0.0)
    sq_acc = float(0.0)
    for j in range(nq):
        v = joint_qd[w, j]
        acc = (v - prev_joint_qd[w, j]) / dt
        sq_v += v * v
        sq_acc += acc * acc
    x_v = sq_v / float(wp.max(nq, 1))
    x_acc = sq_acc / float(wp.max(nq, 1))

    x = _vec9(e_j2, e_rh * e_rh, e_p * e_p, e_ro * e_ro, e_d2, e_c2, x_a, x_v, x_acc)
    scale = _vec9(w_kin, w_kin, 1.0, 1.0, 1.0, 1.0, w_energy, w_energy, w_energy)
    total = float(0.0)
    for t in range(9):
        r = wp.exp(-scale[t] * lambdas[t] * x[t])
        reward_terms[w, t] = r
        total += weights[t] * r
    reward[w] = total

    errors[w, 0] = wp.sqrt(e_j2)
    errors[w, 1] = e_p
    errors[w, 2] = e_ro
    errors[w, 3] = wp.sqrt(e_d2)
    errors[w, 4] = mismatch


def compute_rewards(
    seq: wp.array,
    frame: wp.array,
    kp_pos: wp.array,
    root_pose: wp.array,
    obj_pose: wp.array,
    surf_vec: wp.array,
    contact: wp.array,
    action: wp.array,
    prev_action: wp.array,
    joint_qd: wp.array,
    prev_joint_qd: wp.array,
    dt: float,
    ref: ReferenceArrays,
    kmap: KeypointMap,
    weights: wp.array,
    lambdas: wp.array,
    reward_terms: wp.array,
    reward: wp.array,
    errors: wp.array,
    dist_scale: float = 0.20,
    energy_floor: float = 0.1,
    weight_floor: float = 0.0,
) -> None:
    """Fused reward for ``N`` worlds (one launch).

    Args:
        seq, frame: (N,) int32, each world's reference sequence and frame (clamped to the sequence).
        kp_pos: (N, Kr) vec3, robot keypoints [m, world].
        root_pose: (N,) transform, robot root (wrist) pose.
        obj_pose: (N,) transform, object pose.
        surf_vec: (N, P) vec3, robot D [m, world] (:func:`surface.surface_vectors`) at P >= Kr
            query points, the Kr keypoints first (``kmap.robot`` indexes both).
        contact: (N, B) float32, robot C flags.
        action, prev_action: (N, A) float32, PD targets this and last control step.
        joint_qd, prev_joint_qd: (N, Dq) float32, hand joint velocities now and one control step ago.
        dt: control step [s].
        ref: reference arrays (S, F, Kh); kmap: the mapping M.
        weights, lambdas: (T,) float32, T = len(REWARD_TERMS).
        reward_terms: output (N, T) float32; reward: output (N,) float32;
        errors: output (N, 5) float32, columns :data:`ERROR_TERMS`.
        dist_scale: D at which the kinematic weight reaches 1 [m]; energy_floor: w_E far away.
        weight_floor: lower bound of the kinematic weight, ``w = max(weight_floor, min(1, D_min /
            dist_scale))`` in [0, 1]: 0 is the paper's weight, 1 a uniform one (full hand tracking
            everywhere, the w/o-RSE ablation's).
    """
    if not 0.0 <= weight_floor <= 1.0:
        raise KernelArgumentError(f"compute_rewards: weight_floor must be in [0, 1], got {weight_floor}")
    check_array("seq", seq, wp.int32, (None,))
    n = seq.shape[0]
    check_array("kp_pos", kp_pos, wp.vec3, (n, None))
    check_array("contact", contact, wp.float32, (n, None))
    check_array("action", action, wp.float32, (n, None))
    check_array("joint_qd", joint_qd, wp.float32, (n, None))
    ref.validate()
    kmap.check_shapes()
    t = len(REWARD_TERMS)
    dev = common_device(seq=seq, frame=frame, kp_pos=kp_pos, root_pose=root_pose, obj_pose=obj_pose,
                        surf_vec=surf_vec, contact=contact, action=action, prev_action=prev_action,
                        joint_qd=joint_qd, prev_joint_qd=prev_joint_qd, ref=ref.keypoints, kmap=kmap.robot,
                        weights=weights, lambdas=lambdas, reward_terms=reward_terms, reward=reward, errors=errors)
    check_array("frame", frame, wp.int32, (n,))
    check_array("root_pose", root_pose, wp.transform, (n,))
    check_array("obj_pose", obj_pose, wp.transform, (n,))
    check_array("surf_vec", surf_vec, wp.vec3, (n, None))
    if surf_vec.shape[1] < kp_pos.shape[1]:
        raise KernelArgumentError(f"surf_vec: {surf_vec.shape[1]} points, fewer than the {kp_pos.shape[1]} keypoints "
                                  f"(D starts with the keypoints)")
    check_array("prev_action", prev_action, wp.float32, action.shape)
    check_array("prev_joint_qd", prev_joint_qd, wp.float32, joint_qd.shape)
    check_array("weights", weights, wp.float32, (t,))
    check_array("lambdas", lambdas, wp.float32, (t,))
    check_array("reward_terms", reward_terms, wp.float32, (n, t))
    check_array("reward", reward, wp.float32, (n,))
    check_array("errors", errors, wp.float32, (n, len(ERROR_TERMS)))
    wp.launch(_reward_kernel, dim=n, device=dev,
              inputs=[seq, frame, kp_pos, root_pose, obj_pose, surf_vec, contact, action, prev_action, joint_qd,
                      prev_joint_qd, float(dt), ref.keypoints, ref.wrist_rot, ref.obj_pose, ref.surf_vec,
                      ref.surf_dist, ref.contact, ref.length, kmap.robot, kmap.ref, kmap.contact_robot,
                      kmap.contact_ref, kmap.align_quat, weights, lambdas, float(dist_scale), float(energy_floor),
                      float(weight_floor)],
              outputs=[reward_terms, reward, errors])
