"""RSE scope kernels (record, envelope update, start weights, sampling) against NumPy oracles."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

import dexplore_kernels as dk

wp.config.log_level = wp.LOG_WARNING


def _envelope_oracle(r0, kinit, kmin, length, min_visits, per_criterion):
    """kappa[s, f, c] = clip(kinit[c] * N_fail / N_total, kmin[c], kinit[c]), N_fail the rollouts
    that failed by c (per_criterion) or by any criterion; kinit under the guard / past the end."""
    s, f = r0.shape[:2]
    want = np.empty((s, f, 5))
    for i in range(s):
        for j in range(f):
            if j < length[i] and r0[i, j, 0] >= min_visits:
                failed = r0[i, j, 2:7] if per_criterion else r0[i, j, 1]
                want[i, j] = np.clip(kinit * failed / r0[i, j, 0], kmin, kinit)
            else:
                want[i, j] = kinit
    return want


@pytest.mark.parametrize("per_criterion", [True, False])
def test_record_and_update_with_guard_decay_and_freeze(per_criterion):
    s, f = 2, 5
    kinit = np.array([0.2, 0.1, 1.0, 0.05, 4.0], np.float32)
    kmin = np.array([0.02, 0.01, 0.1, 0.005, 1.0], np.float32)
    length = np.array([5, 3], np.int32)
    visits, fails, env = wp.zeros((s, f), dtype=float), wp.zeros((s, f, 5), dtype=float), wp.zeros((s, f, 5), dtype=float)
    rollouts = wp.zeros((s, f, 7), dtype=float)
    dk.scope_reset(wp.array(kinit, dtype=float), visits, fails, rollouts, env)
    np.testing.assert_array_equal(env.numpy(), np.broadcast_to(kinit, (s, f, 5)))
    rng = np.random.default_rng(0)
    n = 4
    v0, f0, r0 = np.zeros((s, f)), np.zeros((s, f, 5)), np.zeros((s, f, 7))
    for _ in range(30):
        seq = rng.integers(0, s, n).astype(np.int32)
        frame = rng.integers(0, 3, n).astype(np.int32)
        crit = (rng.uniform(size=(n, 7)) < 0.3).astype(np.int32)
        eplen = rng.integers(0, 5, n).astype(np.int32)
        done = (rng.uniform(size=n) < 0.6).astype(np.int32)
        dk.scope_record(wp.array(seq, dtype=wp.int32), wp.array(frame, dtype=wp.int32),
                        wp.array(crit, dtype=wp.int32), visits, fails)
        dk.scope_record_rollouts(wp.array(seq, dtype=wp.int32), wp.array(frame, dtype=wp.int32),
                                 wp.array(eplen, dtype=wp.int32), wp.array(done, dtype=wp.int32),
                                 wp.array(crit, dtype=wp.int32), rollouts)
        for w in range(n):
            v0[seq[w], frame[w]] += 1
            f0[seq[w], frame[w]] += crit[w, :5]
            if done[w] and not crit[w, 6]:  # diverged rollouts are not counted
                lo = max(frame[w] - max(eplen[w], 1) + 1, 0)
                r0[seq[w], lo:frame[w] + 1, 0] += 1
                r0[seq[w], lo:frame[w] + 1, 1] += float(crit[w, :5].any())
                r0[seq[w], lo:frame[w] + 1, 2:7] += crit[w, :5]
    np.testing.assert_allclose(visits.numpy(), v0)
    np.testing.assert_allclose(fails.numpy(), f0)
    np.testing.assert_allclose(rollouts.numpy(), r0)

    min_visits, decay = 6.0, 0.9
    env_before = env.numpy().copy()
    dk.scope_update(wp.array(kinit, dtype=float), wp.array(kmin, dtype=float), wp.array(length, dtype=wp.int32),
                    visits, fails, rollouts, env, min_visits=min_visits, decay=decay, freeze=True,
                    per_criterion=per_criterion)
    np.testing.assert_array_equal(env.numpy(), env_before)        # frozen: envelopes unchanged
    np.testing.assert_allclose(visits.numpy(), v0 * decay, rtol=1e-6)  # counts still decay
    np.testing.assert_allclose(rollouts.numpy(), r0 * decay, rtol=1e-6)
    v0, f0, r0 = v0 * decay, f0 * decay, r0 * decay

    dk.scope_update(wp.array(kinit, dtype=float), wp.array(kmin, dtype=float), wp.array(length, dtype=wp.int32),
                    visits, fails, rollouts, env, min_visits=min_visits, decay=decay, per_criterion=per_criterion)
    want = _envelope_oracle(r0, kinit, kmin, length, min_visits, per_criterion)
    np.testing.assert_allclose(env.numpy(), want, rtol=1e-5)
    other = _envelope_oracle(r0, kinit, kmin, length, min_visits, not per_criterion)
    assert not np.allclose(want, other, rtol=1e-3)  # the two rules disagree on this history
    assert (r0[..., 0] < min_visits).any() and (r0[..., 0] >= min_visits).any()  # both branches exercised
    ratio = np.divide(r0[..., 1], r0[..., 0], out=np.ones_like(r0[..., 0]), where=r0[..., 0] > 0)
    assert ((ratio > 0.05) & (ratio < 0.95) & (r0[..., 0] >= min_visits)).any()  # a ratio strictly inside
    np.testing.assert_allclose(fails.numpy(), f0 * decay, rtol=1e-5)
    np.testing.assert_allclose(rollouts.numpy(), r0 * decay, rtol=1e-5)


def test_a_contact_failure_leaves_the_object_envelopes_to_tighten():
    """20 rollouts through frame 0, 10 ended by contacts (V) alone: per criterion, V's envelope
    is kinit * 10 / 20 and the others, with no failures of their own, fall to their floors; the
    any-criterion rule holds all five at kinit / 2 (the floors permitting)."""
    kinit = np.array([0.12, 0.10, 1.2, 0.25, 4.0], np.float32)
    kmin = np.array([0.08, 0.05, 0.5, 0.08, 1.0], np.float32)
    got = {}
    for rule in (True, False):
        roll = np.zeros((1, 2, 7), np.float32)
        roll[0, 0, 0], roll[0, 0, 1], roll[0, 0, 6] = 20.0, 10.0, 10.0
        arrs = [wp.zeros((1, 2), dtype=float), wp.zeros((1, 2, 5), dtype=float), wp.array(roll, dtype=float),
                wp.zeros((1, 2, 5), dtype=float)]
        dk.scope_update(wp.array(kinit, dtype=float), wp.array(kmin, dtype=float), wp.array([2], dtype=wp.int32),
                        *arrs, min_visits=20.0, decay=1.0, per_criterion=rule)
        got[rule] = arrs[3].numpy()[0, 0]
    np.testing.assert_allclose(got[True], [0.08, 0.05, 0.5, 0.08, 2.0], rtol=1e-6)
    np.testing.assert_allclose(got[False], [0.08, 0.05, 0.6, 0.125, 2.0], rtol=1e-6)


def test_rollout_credit_window_and_guards():
    """A failed rollout of 4 steps ending at frame 6 credits frames 3..6 (its last 2 with window=2);
    a success credits N_total only; a diverged one and a running one nothing."""
    s, f = 1, 10
    roll = wp.zeros((s, f, 7), dtype=float)
    seq = np.zeros(4, np.int32)
    frame = np.array([6, 9, 4, 2], np.int32)
    eplen = np.array([4, 3, 2, 5], np.int32)
    done = np.array([1, 1, 1, 0], np.int32)
    crit = np.zeros((4, 7), np.int32)
    crit[0, 1] = 1             # object position
    crit[1, 5] = 1             # time_out: success
    crit[2, 6] = crit[2, 0] = 1  # diverged
    crit[3, 4] = 1             # not done: ignored
    args = [wp.array(a, dtype=wp.int32) for a in (seq, frame, eplen, done, crit)]
    dk.scope_record_rollouts(*args, roll)
    got = roll.numpy()
    want = np.zeros((f, 7))
    want[3:7, 0] += 1
    want[3:7, 1] += 1
    want[3:7, 2 + 1] += 1      # failed by criterion II only
    want[7:10, 0] += 1
    np.testing.assert_array_equal(got[0], want)
    roll.zero_()
    dk.scope_record_rollouts(*args, roll, window=2)
    want = np.zeros((f, 7))
    want[5:7, [0, 1, 3]] += 1
    want[8:10, 0] += 1
    np.testing.assert_array_equal(roll.numpy()[0], want)
    with pytest.raises(ValueError, match="window"):
        dk.scope_record_rollouts(*args, roll, window=-1)
    with pytest.raises(dk.KernelArgumentError, match="rollouts"):
        dk.scope_record_rollouts(*args, wp.zeros((s, f, 2), dtype=float))  # the any-criterion layout


def _start_weights_oracle(visits, fails, length, eps, mix, first):
    want = np.zeros(visits.shape)
    for i in range(len(length)):
        nv = max(length[i] - 1, 1)
        p = (fails[i, :nv].sum(-1) + eps) / (visits[i, :nv] + eps)
        if nv > 1:
            p[0] = 0.0  # no step counts at frame 0
        want[i, :nv] = (1 - first) * ((1 - mix) * p / p.sum() + mix / nv)
        want[i, 0] += first
    return want


@pytest.mark.parametrize("first", [0.0, 0.3])
def test_start_weights_and_sampling(first):
    s, f = 2, 6
    rng = np.random.default_rng(1)
    visits = rng.uniform(0, 10, (s, f)).astype(np.float32)
    visits[0, 2] = 0.0
    visits[:, 0] = 0.0  # as in training: a step counts at the frame it arrives at, never at 0
    fails = rng.uniform(0, 3, (s, f, 5)).astype(np.float32)
    fails[:, 0] = 0.0
    length = np.array([6, 1], np.int32)   # sequence 1: a single frame, the only start is 0
    eps, mix = 1.0, 0.2
    wts, cdf = wp.zeros((s, f), dtype=float), wp.zeros((s, f), dtype=float)
    dk.start_weights(wp.array(visits, dtype=float), wp.array(fails, dtype=float), wp.array(length, dtype=wp.int32),
                     wts, cdf, eps=eps, uniform_mix=mix, first_frame=first)
    want = _start_weights_oracle(visits, fails, length, eps, mix, first)
    np.testing.assert_allclose(wts.numpy(), want, rtol=1e-5, atol=1e-7)
    # the uncounted frame 0 gets its uniform share and the first-frame share, no priority
    assert wts.numpy()[0, 0] == pytest.approx(first + (1 - first) * mix / 5, rel=1e-5)
    np.testing.assert_allclose(wts.numpy().sum(-1), 1.0, rtol=1e-5)
    c = cdf.numpy()
    np.testing.assert_allclose(c[0, :4], np.cumsum(want[0])[:4], rtol=1e-5)
    np.testing.assert_array_equal(c[0, 4:], 1.0)
    np.testing.assert_array_equal(c[1], 1.0)
    with pytest.raises(ValueError, match="first_frame"):
        dk.start_weights(wp.array(visits, dtype=float), wp.array(fails, dtype=float),
                         wp.array(length, dtype=wp.int32), wts, cdf, first_frame=1.5)

    n = 8
    u = np.linspace(0.0, 0.999, n).astype(np.float32)
    seq = np.array([0] * 6 + [1] * 2, np.int32)
    mask = np.array([1, 1, 1, 1, 1, 0, 1, 1], np.int32)
    frame = wp.full(n, 42, dtype=wp.int32)
    dk.sample_start_frames(wp.array(seq, dtype=wp.int32), wp.array(u, dtype=float), wp.array(mask, dtype=wp.int32),
                           cdf, wp.array(length, dtype=wp.int32), frame)
    got = frame.numpy()
    for w in range(n):
        if not mask[w]:
            assert got[w] == 42
        elif seq[w] == 1:
            assert got[w] == 0
        else:
            assert got[w] == int(np.searchsorted(c[0, :5], u[w], side="right"))


def test_draw_uniforms_advances():
    counter = wp.zeros(1, dtype=wp.int32)
    a, b = wp.zeros(16, dtype=float), wp.zeros(16, dtype=float)
    dk.draw_uniforms(counter, a, seed=3)
    dk.draw_uniforms(counter, b, seed=3)
    assert counter.numpy()[0] == 2
    assert np.all((a.numpy() >= 0) & (a.numpy() < 1)) and not np.allclose(a.numpy(), b.numpy())
    assert len(np.unique(a.numpy())) == 16
