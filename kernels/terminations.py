"""Early terminations I-V, time-out and divergence, one thread per world.

Criteria (paper, read as allowed errors; DESIGN.md): a world fails at its reference frame
``f`` when

- (I)   keypoint error   ``errors[w, 0] > envelope[s, f, 0]``  [m]
- (II)  object position  ``errors[w, 1] > envelope[s, f, 1]``  [m]
- (III) object rotation  ``errors[w, 2] > envelope[s, f, 2]``  [rad]
- (IV)  surface vectors  ``errors[w, 3] > envelope[s, f, 3]``  [m]
- (V)   contacts: ``errors[w, 4] > envelope[s, f, 4]`` mismatched contact pairs during a
        manipulation frame (``ref.manip[s, f] != 0``) for ``contact_patience`` (10) consecutive
        control steps. Its envelope is a number of pairs tolerated, scoped like I-IV.
        The per-world counter counts consecutive mismatching manipulation steps and resets to 0
        on any other step (and when the world is done).

A world whose ``diverged`` flag is set, or whose errors are not finite, is done with the
``diverged`` column set (and no failure criterion: RSE does not count it). A world at the last
frame of its sequence (``frame >= length - 1``) without a failure is done with ``time_out = 1``
(bootstrap the value there). ``enabled[c]`` = 0 switches criterion c (0..4) off.
"""

from __future__ import annotations

import warp as wp

from .checks import check_array, common_device
from .reference import ReferenceArrays

wp.set_module_options({"enable_backward": False})

__all__ = ["TERMINATION_CRITERIA", "compute_terminations"]

TERMINATION_CRITERIA = (
    "keypoints",
    "object_position",
    "object_rotation",
    "surface_vectors",
    "contacts",
    "time_out",
    "diverged",
)
"""Column order of ``criterion``: the five failure criteria I-V, then time-out and divergence."""


@wp.kernel
def _termination_kernel(
    errors: wp.array(dtype=float, ndim=2),
    seq: wp.array(dtype=wp.int32),
    frame: wp.array(dtype=wp.int32),
    envelope: wp.array(dtype=float, ndim=3),
    ref_manip: wp.array(dtype=wp.int32, ndim=2),
    ref_length: wp.array(dtype=wp.int32),
    diverged: wp.array(dtype=wp.int32),
    enabled: wp.array(dtype=wp.int32),
    contact_patience: int,
    # outputs
    mismatch_count: wp.array(dtype=wp.int32),
    done: wp.array(dtype=wp.int32),
    time_out: wp.array(dtype=wp.int32),
    criterion: wp.array(dtype=wp.int32, ndim=2),
):
    """One thread = one world ``w``: reads ``errors[w]`` (5,), its (seq, frame), the envelope row
    ``envelope[s, f]`` (5,); updates ``mismatch_count[w]``; writes ``done[w]``, ``time_out[w]`` and
    ``criterion[w, :]`` (7,) as 0/1."""
    w = wp.tid()
    s = seq[w]
    length = ref_length[s]
    f = wp.clamp(frame[w], 0, length - 1)

    bad = diverged[w] != 0
    for c in range(5):
        if not wp.isfinite(errors[w, c]):
            bad = True

    fail = int(0)
    for c in range(4):
        fired = 0
        if not bad and enabled[c] != 0 and errors[w, c] > envelope[s, f, c]:
            fired = 1
            fail = 1
        criterion[w, c] = fired

    count = mismatch_count[w]
    if ref_manip[s, f] != 0 and errors[w, 4] > envelope[s, f, 4] and not bad:
        count += 1
    else:
        count = 0
    fired_c = 0
    if enabled[4] != 0 and count >= contact_patience:
        fired_c = 1
        fail = 1
    criterion[w, 4] = fired_c

    out = 0
    if not bad and fail == 0 and frame[w] >= length - 1:
        out = 1
    criterion[w, 5] = out
    criterion[w, 6] = wp.where(bad, 1, 0)
    time_out[w] = out
    is_done = bad or fail != 0 or out != 0
    done[w] = wp.where(is_done, 1, 0)
    mismatch_count[w] = wp.where(is_done, 0, count)


def compute_terminations(
    errors: wp.array,
    seq: wp.array,
    frame: wp.array,
    envelope: wp.array,
    ref: ReferenceArrays,
    diverged: wp.array,
    enabled: wp.array,
    mismatch_count: wp.array,
    done: wp.array,
    time_out: wp.array,
    criterion: wp.array,
    contact_patience: int = 10,
) -> None:
    """Terminations for ``N`` worlds (one launch).

    Args:
        errors: (N, 5) float32 from :func:`rewards.compute_rewards` (columns ``ERROR_TERMS``).
        seq, frame: (N,) int32 reference sequence and frame of each world.
        envelope: (S, F, 5) float32 allowed errors kappa per (sequence, frame, criterion I-V); the
            V column is the number of mismatched contact pairs a step may have and still agree.
        ref: reference arrays (uses ``manip`` and ``length``).
        diverged: (N,) int32, nonzero where the sim flagged the world (NaN, blow-up).
        enabled: (5,) int32, 0 switches criterion I..V off.
        mismatch_count: in/out (N,) int32, consecutive contact-mismatch steps (zero at reset).
        done, time_out: outputs (N,) int32 0/1; criterion: output (N, 7) int32 0/1,
            columns ``TERMINATION_CRITERIA``.
        contact_patience: consecutive disagreeing steps that fire criterion V.
    """
    check_array("seq", seq, wp.int32, (None,))
    n = seq.shape[0]
    ref.validate()
    s, f, _ = ref.shape
    dev = common_device(errors=errors, seq=seq, frame=frame, envelope=envelope, ref=ref.manip, diverged=diverged,
                        enabled=enabled, mismatch_count=mismatch_count, done=done, time_out=time_out,
                        criterion=criterion)
    check_array("errors", errors, wp.float32, (n, 5))
    check_array("frame", frame, wp.int32, (n,))
    check_array("envelope", envelope, wp.float32, (s, f, 5))
    check_array("diverged", diverged, wp.int32, (n,))
    check_array("enabled", enabled, wp.int32, (5,))
    check_array("mismatch_count", mismatch_count, wp.int32, (n,))
    check_array("done", done, wp.int32, (n,))
    check_array("time_out", time_out, wp.int32, (n,))
    check_array("criterion", criterion, wp.int32, (n, len(TERMINATION_CRITERIA)))
    wp.launch(_termination_kernel, dim=n, device=dev,
              inputs=[errors, seq, frame, envelope, ref.manip, ref.length, diverged, enabled,
                      int(contact_patience)],
              outputs=[mismatch_count, done, time_out, criterion])
