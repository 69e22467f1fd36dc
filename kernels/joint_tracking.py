"""Joint-angle tracking term of the strict tracker: one thread per world adds
``weight * exp(-lambda * e_q^2)`` to the world's reward, with ``e_q^2`` the mean over the finger
joints of ``(q - q_hat)^2`` [rad^2] against the robot reference's joint angles at the world's frame
(clamped to its sequence), and writes ``e_q`` [rad] (the RMS joint error).
"""

from __future__ import annotations

import warp as wp

from .checks import check_array, common_device

wp.set_module_options({"enable_backward": False})

__all__ = ["joint_tracking_reward"]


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
