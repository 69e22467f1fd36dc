"""The strict tracker's robot-reference kernels: its joint-angle tracking reward and the
observation part that shows the policy those targets.

:func:`joint_tracking_reward`: one thread per world adds ``weight * exp(-lambda * e_q^2)`` to the
world's reward, with ``e_q^2`` the mean over the finger joints of ``(q - q_hat)^2`` [rad^2] against
the robot reference's joint angles at the world's frame (clamped to its sequence), and writes
``e_q`` [rad] (the RMS joint error).

:func:`build_strict_observations`: per goal horizon ``K[j]`` (reference frame
``min(frame + K[j], length - 1)``, as the main goal blocks), ``strict{j}/joint_delta`` (J,
``q_hat - q`` [rad]) and ``strict{j}/root_pos_delta`` (3, the reference root position minus the
robot root's, in the root frame [m], canonicalized as :mod:`observations`); layout
:func:`strict_observation_layout`. The root's rotation target is already the main row's
``wrist_rot_delta`` (the strict task's bank holds the robot root rotation there).
"""

from __future__ import annotations

import warp as wp

from collections.abc import Sequence

from .checks import KernelArgumentError, check_array, common_device
from .frames import canonical_rotation

wp.set_module_options({"enable_backward": False})

__all__ = ["joint_tracking_reward", "strict_observation_layout", "build_strict_observations"]


@wp.kernel
def _joint_tracking_kernel(
    seq: wp.array(dtype=wp.int32),
    frame: wp.array(dtype=wp.int32),
    joint_q: wp.array(dtype=float, ndim=2),
    ref_q: wp.array(dtype=float, ndim=3),
    length: wp.array(dtype=wp.int32),
    weight: float,
    lam: float,
    reward: wp.array(dtype=float),
    joint_error: wp.array(dtype=float),
):
    """World ``w``: reads ``joint_q[w]`` (J,) and ``ref_q[seq[w], frame[w]]`` (J,); adds to ``reward[w]``,
    writes ``joint_error[w]``."""
    w = wp.tid()
    s = seq[w]
    f = wp.clamp(frame[w], 0, length[s] - 1)
    nj = joint_q.shape[1]
    sq = float(0.0)
    for j in range(nj):
        d = joint_q[w, j] - ref_q[s, f, j]
        sq += d * d
    e2 = sq / float(wp.max(nj, 1))
    reward[w] = reward[w] + weight * wp.exp(-lam * e2)
    joint_error[w] = wp.sqrt(e2)


def joint_tracking_reward(seq: wp.array, frame: wp.array, joint_q: wp.array, ref_q: wp.array, length: wp.array,
                          weight: float, lam: float, reward: wp.array, joint_error: wp.array) -> None:
    """Add the joint-tracking term for ``N`` worlds (one launch).

    Args:
        seq, frame: (N,) int32 sequence and frame of each world.
        joint_q: (N, J) float32 finger joint angles [rad].
        ref_q: (S, F, J) float32 reference joint angles; length: (S,) int32 frames per sequence.
        weight, lam: the term's weight and lambda.
        reward: in/out (N,) float32; joint_error: output (N,) float32 RMS joint error [rad].
    """
    check_array("seq", seq, wp.int32, (None,))
    n = seq.shape[0]
    check_array("joint_q", joint_q, wp.float32, (n, None))
    check_array("ref_q", ref_q, wp.float32, (None, None, joint_q.shape[1]))
    check_array("frame", frame, wp.int32, (n,))
    check_array("length", length, wp.int32, (ref_q.shape[0],))
    check_array("reward", reward, wp.float32, (n,))
    check_array("joint_error", joint_error, wp.float32, (n,))
    dev = common_device(seq=seq, frame=frame, joint_q=joint_q, ref_q=ref_q, length=length, reward=reward,
                        joint_error=joint_error)
    wp.launch(_joint_tracking_kernel, dim=n, device=dev,
              inputs=[seq, frame, joint_q, ref_q, length, float(weight), float(lam)], outputs=[reward, joint_error])


def strict_observation_layout(joint_count: int, horizons: Sequence[int], start: int = 0) -> list[tuple[str, int, int]]:
    """``[(name, start, size), ...]`` of the strict part for J = ``joint_count`` finger joints and
    the goal ``horizons``, its first column at ``start`` (the main row's length)."""
    if int(joint_count) < 0 or not len(horizons) or int(start) < 0:
        raise KernelArgumentError(f"strict_observation_layout: joint_count and start must be >= 0 and horizons "
                                  f"non-empty, got {joint_count}, {start}, horizons {tuple(horizons)}")
    out, o = [], int(start)
    for j in range(len(horizons)):
        for name, size in (("joint_delta", int(joint_count)), ("root_pos_delta", 3)):
            out.append((f"strict{j}/{name}", o, size))
            o += size
    return out


@wp.kernel
def _strict_observation_kernel(
    seq: wp.array(dtype=wp.int32),
    frame: wp.array(dtype=wp.int32),
    joint_q: wp.array(dtype=float, ndim=2),
    root_pose: wp.array(dtype=wp.transform),
    ref_q: wp.array(dtype=float, ndim=3),
    ref_root: wp.array(dtype=float, ndim=3),
    length: wp.array(dtype=wp.int32),
    horizons: wp.array(dtype=wp.int32),
    start: int,
    heading_only: int,
    obs: wp.array(dtype=float, ndim=2),
):
    """Thread (world w, horizon j) writes ``obs[w, start + j*(J+3) : start + (j+1)*(J+3)]``."""
    w, j = wp.tid()
    s = seq[w]
    f = wp.clamp(frame[w] + horizons[j], 0, length[s] - 1)
    nj = joint_q.shape[1]
    o = start + j * (nj + 3)
    for k in range(nj):
        obs[w, o + k] = ref_q[s, f, k] - joint_q[w, k]
    X = root_pose[w]
    r = canonical_rotation(wp.transform_get_rotation(X), heading_only)
    p_hat = wp.vec3(ref_root[s, f, 0], ref_root[s, f, 1], ref_root[s, f, 2])
    d = wp.quat_rotate_inv(r, p_hat - wp.transform_get_translation(X))
    obs[w, o + nj] = d[0]
    obs[w, o + nj + 1] = d[1]
    obs[w, o + nj + 2] = d[2]


def build_strict_observations(seq: wp.array, frame: wp.array, joint_q: wp.array, root_pose: wp.array,
                              ref_q: wp.array, ref_root: wp.array, length: wp.array, horizons: wp.array,
                              obs: wp.array, start: int, heading_only: bool = False) -> None:
    """Write the strict part of ``N`` worlds' observation rows (one launch of N x H threads).

    Args:
        seq, frame: (N,) int32 sequence and current frame of each world.
        joint_q: (N, J) float32 finger joint angles [rad]; root_pose: (N,) transform of the robot root.
        ref_q: (S, F, J) float32 reference joint angles; ref_root: (S, F, 7) float32 reference root
            pose (position [m], quaternion xyzw); length: (S,) int32 frames per sequence.
        horizons: (H,) int32 frames ahead of each block (the main row's goal horizons).
        obs: in/out (N, O) float32; columns ``start : start + H * (J + 3)`` are written, the others
            left alone. heading_only: canonicalize by the root's heading only (as the main row).
    """
    check_array("seq", seq, wp.int32, (None,))
    n = seq.shape[0]
    check_array("joint_q", joint_q, wp.float32, (n, None))
    nj = joint_q.shape[1]
    check_array("ref_q", ref_q, wp.float32, (None, None, nj))
    s, f = ref_q.shape[0], ref_q.shape[1]
    check_array("ref_root", ref_root, wp.float32, (s, f, 7))
    check_array("frame", frame, wp.int32, (n,))
    check_array("root_pose", root_pose, wp.transform, (n,))
    check_array("length", length, wp.int32, (s,))
    check_array("horizons", horizons, wp.int32, (None,))
    h = horizons.shape[0]
    check_array("obs", obs, wp.float32, (n, None))
    if int(start) < 0 or obs.shape[1] < int(start) + h * (nj + 3):
        raise KernelArgumentError(f"obs: {obs.shape[1]} columns, the strict part needs {int(start)} + {h} x "
                                  f"({nj} + 3)")
    dev = common_device(seq=seq, frame=frame, joint_q=joint_q, root_pose=root_pose, ref_q=ref_q, ref_root=ref_root,
                        length=length, horizons=horizons, obs=obs)
    wp.launch(_strict_observation_kernel, dim=(n, h), device=dev,
              inputs=[seq, frame, joint_q, root_pose, ref_q, ref_root, length, horizons, int(start),
                      int(bool(heading_only))], outputs=[obs])
