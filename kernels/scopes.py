"""Reference-scoped exploration (RSE): per-frame failure statistics, adaptive envelopes, and
prioritized start-frame sampling.

State (owned by the env, saved in checkpoints):

- ``visits (S, F)`` float32: decayed number of control steps any world spent at (sequence, frame).
- ``fails (S, F, 5)`` float32: decayed number of terminations at that frame, per criterion I-V
  (a world terminated by several criteria counts once for each).
- ``rollouts (S, F, 7)`` float32: decayed number of finished rollouts that visited the frame
  (``[..., 0]``, the paper's N_total), of those that ended in an early termination by any of
  criteria I-V (``[..., 1]``), and of those that ended by criterion c (``[..., 2 + c]``, c = 0..4;
  a rollout ended by several criteria counts for each): the paper's N_fail of each criterion.
- ``envelope (S, F, 5)`` float32: the allowed errors kappa of criteria I-V (for V, the number of
  mismatched contact pairs a step may have; V still fires only after its patience).

:func:`scope_record` (every control step, after the terminations) adds the visits and failures
with atomics; :func:`scope_record_rollouts` (same place) credits each rollout that ended this step
to every frame it visited (or its last ``window`` frames). :func:`scope_update` (e.g. once per PPO
iteration) sets, for each criterion ``c``,
``kappa[s,f,c] = clamp(kappa_init[c] * rollouts[s,f,2+c] / rollouts[s,f,0], kappa_min[c], kappa_init[c])``
(``per_criterion``, the default; ``rollouts[s,f,1]``, the any-criterion count, for every c
otherwise) where ``rollouts[s,f,0] >= min_visits``, and ``kappa_init[c]`` on frames with fewer
finished rollouts (the guard), then multiplies all counts by ``decay`` so that old statistics fade.
This is the paper's ``kappa = kappa_init * N_fail / N_total`` for "each termination criterion",
with N counted over rollouts: while most rollouts through a frame fail by a criterion, its
envelope stays near its wide initial value, and it tightens as rollouts through the frame stop
failing by it (a frame that fails on contacts alone tightens the object envelopes).
``freeze=1`` leaves the envelopes untouched (the "w/o RSE" ablation; counts still accumulate and
decay).

Start sampling (:func:`start_weights`, :func:`sample_start_frames`): over the valid start frames
``0..length-2`` (the last frame would time out at once; ``0`` if length is 1), priority
``p_f = (sum_c fails[s,f,c] + eps) / (visits[s,f] + eps)`` (frames where rollouts terminate often,
and unvisited frames, rank high), normalized per sequence and mixed with the uniform distribution:
``weight_f = (1 - uniform_mix) * p_f / sum p + uniform_mix / n_valid``. Frame 0 has ``p_0 = 0``
when other start frames exist: a step's visit and failure count at the frame it arrives at, so
frame 0 is never counted and would otherwise keep the unvisited frames' top priority for the
whole run (it has its uniform share and the ``first_frame`` share of the env's starts).
"""

from __future__ import annotations

import warp as wp

from .checks import check_array, common_device

wp.set_module_options({"enable_backward": False})

ROLLOUT_COLUMNS = 7
"""Columns of ``rollouts``: N_total, N_fail by any criterion, N_fail by each of criteria I-V."""

__all__ = ["ROLLOUT_COLUMNS", "scope_reset", "scope_record", "scope_record_rollouts", "scope_update", "start_weights", "sample_start_frames", "draw_uniforms"]


@wp.kernel
def _reset_kernel(
    kappa_init: wp.array(dtype=float),
    # outputs
    visits: wp.array(dtype=float, ndim=2),
    fails: wp.array(dtype=float, ndim=3),
    rollouts: wp.array(dtype=float, ndim=3),
    envelope: wp.array(dtype=float, ndim=3),
):
    """One thread = (sequence, frame): zero the counts, set the envelopes to ``kappa_init``."""
    s, f = wp.tid()
    visits[s, f] = 0.0
    for c in range(fails.shape[2]):
        fails[s, f, c] = 0.0
    for c in range(rollouts.shape[2]):
        rollouts[s, f, c] = 0.0
    for c in range(envelope.shape[2]):
        envelope[s, f, c] = kappa_init[c]


@wp.kernel
def _record_kernel(
    seq: wp.array(dtype=wp.int32),
    frame: wp.array(dtype=wp.int32),
    criterion: wp.array(dtype=wp.int32, ndim=2),
    # outputs
    visits: wp.array(dtype=float, ndim=2),
    fails: wp.array(dtype=float, ndim=3),
):
    """One thread = one world: atomically adds 1 to ``visits[seq, frame]`` and to
    ``fails[seq, frame, c]`` for each failure criterion c (0..4) set in ``criterion[w]``."""
    w = wp.tid()
    s = seq[w]
    f = wp.clamp(frame[w], 0, visits.shape[1] - 1)
    wp.atomic_add(visits, s, f, 1.0)
    for c in range(5):
        if criterion[w, c] != 0:
            wp.atomic_add(fails, s, f, c, 1.0)


@wp.kernel
def _rollout_kernel(
    seq: wp.array(dtype=wp.int32),
    frame: wp.array(dtype=wp.int32),
    episode_len: wp.array(dtype=wp.int32),
    done: wp.array(dtype=wp.int32),
    criterion: wp.array(dtype=wp.int32, ndim=2),
    window: int,
    # outputs
    rollouts: wp.array(dtype=float, ndim=3),
):
    """One thread = one world whose rollout ended this step (``done``; physics divergence is not
    counted): adds 1 to ``rollouts[seq, f, 0]`` for every frame f it visited, the ``episode_len``
    frames up to ``frame`` (its last ``window`` only, if ``window > 0``), also to
    ``rollouts[seq, f, 1]`` if it ended by one of criteria I-V, and to ``rollouts[seq, f, 2 + c]``
    for each criterion c it ended by."""
    w = wp.tid()
    if done[w] == 0 or criterion[w, 6] != 0:
        return
    s = seq[w]
    f1 = wp.clamp(frame[w], 0, rollouts.shape[1] - 1)
    n = wp.max(episode_len[w], 1)
    if window > 0:
        n = wp.min(n, window)
    f0 = wp.max(f1 - n + 1, 0)
    failed = float(0.0)
    for c in range(5):
        if criterion[w, c] != 0:
            failed = 1.0
    for f in range(f0, f1 + 1):
        wp.atomic_add(rollouts, s, f, 0, 1.0)
        if failed > 0.0:
            wp.atomic_add(rollouts, s, f, 1, 1.0)
            for c in range(5):
                if criterion[w, c] != 0:
                    wp.atomic_add(rollouts, s, f, 2 + c, 1.0)


@wp.kernel
def _update_kernel(
    kappa_init: wp.array(dtype=float),
    kappa_min: wp.array(dtype=float),
    ref_length: wp.array(dtype=wp.int32),
    min_visits: float,
    decay: float,
    freeze: int,
    per_criterion: int,
    # outputs
    visits: wp.array(dtype=float, ndim=2),
    fails: wp.array(dtype=float, ndim=3),
    rollouts: wp.array(dtype=float, ndim=3),
    envelope: wp.array(dtype=float, ndim=3),
):
    """One thread = (sequence s, frame f): recomputes ``envelope[s, f, :]`` (5,) from the rollout
    counts, criterion c from its own failure count (``per_criterion``) or every c from the
    any-criterion count (unless ``freeze``; frames past the sequence keep ``kappa_init``), then
    decays all counts."""
    s, f = wp.tid()
    n = rollouts[s, f, 0]
    if freeze == 0:
        for c in range(envelope.shape[2]):
            col = 1
            if per_criterion != 0:
                col = 2 + c
            ratio = float(1.0)
            if n > 0.0:
                ratio = rollouts[s, f, col] / n
            k0 = kappa_init[c]
            kappa = k0
            if f < ref_length[s] and n >= min_visits and n > 0.0:
                kappa = wp.clamp(k0 * ratio, kappa_min[c], k0)
            envelope[s, f, c] = kappa
    visits[s, f] = visits[s, f] * decay
    for c in range(5):
        fails[s, f, c] = fails[s, f, c] * decay
    for c in range(rollouts.shape[2]):
        rollouts[s, f, c] = rollouts[s, f, c] * decay


@wp.func
def _priority(visits: wp.array(dtype=float, ndim=2), fails: wp.array(dtype=float, ndim=3), s: int, f: int,
              n_valid: int, eps: float):
    """``p_f = (sum_c fails[s, f, c] + eps) / (visits[s, f] + eps)``; 0 for frame 0 when the sequence
    has other start frames (no step is counted at frame 0: a step counts at the frame it arrives at)."""
    if f == 0 and n_valid > 1:
        return 0.0
    fsum = float(0.0)
    for c in range(5):
        fsum += fails[s, f, c]
    return (fsum + eps) / (visits[s, f] + eps)


@wp.kernel
def _weights_kernel(
    visits: wp.array(dtype=float, ndim=2),
    fails: wp.array(dtype=float, ndim=3),
    ref_length: wp.array(dtype=wp.int32),
    eps: float,
    uniform_mix: float,
    first_frame: float,
    # outputs
    weights: wp.array(dtype=float, ndim=2),
    cdf: wp.array(dtype=float, ndim=2),
):
    """One thread = one sequence ``s``: loops over its F frames, writes ``weights[s, :]`` (sum 1
    over the valid start frames, 0 elsewhere) and their running sum ``cdf[s, :]`` (1 past the end).
    A share ``first_frame`` of the mass sits on frame 0, the rest is the mixed distribution."""
    s = wp.tid()
    nf = visits.shape[1]
    n_valid = wp.max(ref_length[s] - 1, 1)
    total = float(0.0)
    for f in range(n_valid):
        total += _priority(visits, fails, s, f, n_valid, eps)
    run = float(0.0)
    for f in range(nf):
        wgt = float(0.0)
        if f < n_valid:
            p = _priority(visits, fails, s, f, n_valid, eps)
            wgt = (1.0 - first_frame) * ((1.0 - uniform_mix) * p / total + uniform_mix / float(n_valid))
            if f == 0:
                wgt += first_frame
        weights[s, f] = wgt
        run += wgt
        if f >= n_valid - 1:
            run = 1.0
        cdf[s, f] = run


@wp.kernel
def _sample_kernel(
    seq: wp.array(dtype=wp.int32),
    uniforms: wp.array(dtype=float),
    mask: wp.array(dtype=wp.int32),
    cdf: wp.array(dtype=float, ndim=2),
    ref_length: wp.array(dtype=wp.int32),
    # outputs
    frame: wp.array(dtype=wp.int32),
):
    """One thread = one world with ``mask[w] != 0``: ``frame[w]`` = first valid frame f of its
    sequence with ``cdf[s, f] > uniforms[w]`` (inverse CDF, binary search); others untouched."""
    w = wp.tid()
    if mask[w] == 0:
        return
    s = seq[w]
    u = uniforms[w]
    lo = int(0)
    hi = wp.max(ref_length[s] - 1, 1) - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if cdf[s, mid] > u:
            hi = mid
        else:
            lo = mid + 1
    frame[w] = lo


@wp.kernel
def _uniforms_kernel(
    rng_counter: wp.array(dtype=wp.int32),
    seed: int,
    # outputs
    out: wp.array(dtype=float),
):
    """One thread = one world: ``out[w]`` uniform in [0, 1) from (seed, counter[0], w)."""
    w = wp.tid()
    state = wp.rand_init(seed + rng_counter[0] * 7919, w)
    out[w] = wp.randf(state)


@wp.kernel
def _advance_counter_kernel(
    # outputs
    rng_counter: wp.array(dtype=wp.int32),
):
    """One thread: ``rng_counter[0] += 1`` so the next (graph-replayed) draw differs."""
    rng_counter[0] = rng_counter[0] + 1


def scope_reset(kappa_init, visits, fails, rollouts, envelope) -> None:
    """Zero ``visits`` (S, F), ``fails`` (S, F, 5) and ``rollouts`` (S, F, 7); set ``envelope``
    (S, F, 5) to ``kappa_init`` (5,)."""
    check_array("visits", visits, wp.float32, (None, None))
    s, f = visits.shape
    dev = common_device(kappa_init=kappa_init, visits=visits, fails=fails, rollouts=rollouts, envelope=envelope)
    check_array("kappa_init", kappa_init, wp.float32, (5,))
    check_array("fails", fails, wp.float32, (s, f, 5))
    check_array("rollouts", rollouts, wp.float32, (s, f, ROLLOUT_COLUMNS))
    check_array("envelope", envelope, wp.float32, (s, f, 5))
    wp.launch(_reset_kernel, dim=(s, f), device=dev, inputs=[kappa_init], outputs=[visits, fails, rollouts, envelope])


def scope_record(seq, frame, criterion, visits, fails) -> None:
    """Count visits and failures of this control step.

    Args:
        seq, frame: (N,) int32, each world's (sequence, frame) at which ``criterion`` was evaluated.
        criterion: (N, 7) int32 from :func:`terminations.compute_terminations`.
        visits: in/out (S, F) float32; fails: in/out (S, F, 5) float32.
    """
    check_array("seq", seq, wp.int32, (None,))
    n = seq.shape[0]
    check_array("visits", visits, wp.float32, (None, None))
    s, f = visits.shape
    dev = common_device(seq=seq, frame=frame, criterion=criterion, visits=visits, fails=fails)
    check_array("frame", frame, wp.int32, (n,))
    check_array("criterion", criterion, wp.int32, (n, 7))
    check_array("fails", fails, wp.float32, (s, f, 5))
    wp.launch(_record_kernel, dim=n, device=dev, inputs=[seq, frame, criterion], outputs=[visits, fails])


def scope_record_rollouts(seq, frame, episode_len, done, criterion, rollouts, window: int = 0) -> None:
    """Credit the rollouts that ended this control step to the frames they visited.

    Args:
        seq, frame: (N,) int32, each world's sequence and the frame at which it was judged.
        episode_len: (N,) int32 control steps since the world's reset (frames visited).
        done: (N,) int32, nonzero where the rollout ended this step.
        criterion: (N, 7) int32 from :func:`terminations.compute_terminations` (a diverged rollout,
            column 6, is not counted; one ended by any of columns 0-4 counts as failed).
        rollouts: in/out (S, F, 7) float32: [..., 0] += 1 per visited frame, [..., 1] += 1 if failed,
            [..., 2 + c] += 1 if it ended by criterion c.
        window: credit only the last ``window`` visited frames (0: all of them).
    """
    check_array("seq", seq, wp.int32, (None,))
    n = seq.shape[0]
    check_array("rollouts", rollouts, wp.float32, (None, None, ROLLOUT_COLUMNS))
    dev = common_device(seq=seq, frame=frame, episode_len=episode_len, done=done, criterion=criterion,
                        rollouts=rollouts)
    check_array("frame", frame, wp.int32, (n,))
    check_array("episode_len", episode_len, wp.int32, (n,))
    check_array("done", done, wp.int32, (n,))
    check_array("criterion", criterion, wp.int32, (n, 7))
    if window < 0:
        raise ValueError(f"window must be >= 0, got {window}")
    wp.launch(_rollout_kernel, dim=n, device=dev, inputs=[seq, frame, episode_len, done, criterion, int(window)],
              outputs=[rollouts])


def scope_update(kappa_init, kappa_min, ref_length, visits, fails, rollouts, envelope, min_visits: float = 20.0,
                 decay: float = 0.99, freeze: bool = False, per_criterion: bool = True) -> None:
    """Recompute the envelopes from the rollout counts, then decay all counts (see module docstring).

    Args:
        kappa_init, kappa_min: (5,) float32, initial (widest) and floor envelopes of criteria I-V.
        ref_length: (S,) int32 sequence lengths.
        visits: in/out (S, F); fails: in/out (S, F, 5); rollouts: in/out (S, F, 7);
            envelope: in/out (S, F, 5), all float32.
        min_visits: frames with fewer (decayed) finished rollouts keep ``kappa_init``.
        decay: factor in (0, 1] applied to the counts after the update.
        freeze: keep the envelopes as they are (ablation "w/o RSE").
        per_criterion: tighten criterion c from the rollouts that failed by c (``rollouts[..., 2 + c]``);
            False: every criterion from the rollouts that failed by any (``rollouts[..., 1]``).
    """
    check_array("visits", visits, wp.float32, (None, None))
    s, f = visits.shape
    dev = common_device(kappa_init=kappa_init, kappa_min=kappa_min, ref_length=ref_length, visits=visits,
                        fails=fails, rollouts=rollouts, envelope=envelope)
    check_array("kappa_init", kappa_init, wp.float32, (5,))
    check_array("kappa_min", kappa_min, wp.float32, (5,))
    check_array("ref_length", ref_length, wp.int32, (s,))
    check_array("fails", fails, wp.float32, (s, f, 5))
    check_array("rollouts", rollouts, wp.float32, (s, f, ROLLOUT_COLUMNS))
    check_array("envelope", envelope, wp.float32, (s, f, 5))
    wp.launch(_update_kernel, dim=(s, f), device=dev,
              inputs=[kappa_init, kappa_min, ref_length, float(min_visits), float(decay), int(bool(freeze)),
                      int(bool(per_criterion))],
              outputs=[visits, fails, rollouts, envelope])


def start_weights(visits, fails, ref_length, weights, cdf, eps: float = 1.0, uniform_mix: float = 0.1,
                  first_frame: float = 0.0) -> None:
    """Prioritized start-frame distribution per sequence:
    ``w_f = (1 - first_frame) * ((1 - uniform_mix) * p_f / sum(p) + uniform_mix / F_valid) + first_frame * [f == 0]``
    with ``p_f = (sum_c fails[f, c] + eps) / (visits[f] + eps)`` over the valid start frames, and
    ``p_0 = 0`` where frames other than 0 are valid (no step counts at frame 0).

    Args:
        visits: (S, F) float32; fails: (S, F, 5) float32; ref_length: (S,) int32.
        weights: output (S, F) float32, sums to 1 per sequence over the valid start frames.
        cdf: output (S, F) float32, running sum of ``weights`` (1.0 from the last valid frame on).
        eps: pseudo-count [visits] in the priority ratio; uniform_mix: share of the uniform distribution;
        first_frame: share of starts put on frame 0 (where evaluation starts), in [0, 1].
    """
    if not 0.0 <= uniform_mix <= 1.0 or not 0.0 <= first_frame <= 1.0:
        raise ValueError(f"start_weights: uniform_mix and first_frame must be in [0, 1], "
                         f"got {uniform_mix}, {first_frame}")
    check_array("visits", visits, wp.float32, (None, None))
    s, f = visits.shape
    dev = common_device(visits=visits, fails=fails, ref_length=ref_length, weights=weights, cdf=cdf)
    check_array("fails", fails, wp.float32, (s, f, 5))
    check_array("ref_length", ref_length, wp.int32, (s,))
    check_array("weights", weights, wp.float32, (s, f))
    check_array("cdf", cdf, wp.float32, (s, f))
    wp.launch(_weights_kernel, dim=s, device=dev,
              inputs=[visits, fails, ref_length, float(eps), float(uniform_mix), float(first_frame)],
              outputs=[weights, cdf])


def sample_start_frames(seq, uniforms, mask, cdf, ref_length, frame) -> None:
    """Draw a start frame for each masked world by inverse CDF.

    Args:
        seq: (N,) int32 sequence of each world; uniforms: (N,) float32 in [0, 1);
        mask: (N,) int32, nonzero = resample this world (e.g. ``done``);
        cdf: (S, F) float32 from :func:`start_weights`; ref_length: (S,) int32.
        frame: in/out (N,) int32, overwritten where ``mask`` is set.
    """
    check_array("seq", seq, wp.int32, (None,))
    n = seq.shape[0]
    check_array("cdf", cdf, wp.float32, (None, None))
    dev = common_device(seq=seq, uniforms=uniforms, mask=mask, cdf=cdf, ref_length=ref_length, frame=frame)
    check_array("uniforms", uniforms, wp.float32, (n,))
    check_array("mask", mask, wp.int32, (n,))
    check_array("ref_length", ref_length, wp.int32, (cdf.shape[0],))
    check_array("frame", frame, wp.int32, (n,))
    wp.launch(_sample_kernel, dim=n, device=dev, inputs=[seq, uniforms, mask, cdf, ref_length], outputs=[frame])


def draw_uniforms(rng_counter, out, seed: int = 0) -> None:
    """Fill ``out`` (N,) float32 with uniforms in [0, 1) and advance ``rng_counter`` (1,) int32 on the
    device (two launches), so a captured CUDA graph draws fresh numbers on every replay."""
    check_array("out", out, wp.float32, (None,))
    dev = common_device(rng_counter=rng_counter, out=out)
    check_array("rng_counter", rng_counter, wp.int32, (1,))
    wp.launch(_uniforms_kernel, dim=out.shape[0], device=dev, inputs=[rng_counter, int(seed)], outputs=[out])
    wp.launch(_advance_counter_kernel, dim=1, device=dev, inputs=[], outputs=[rng_counter])
