"""Termination kernel against a NumPy oracle, stepped over several control steps."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

import dexplore_kernels as dk

wp.config.log_level = wp.LOG_WARNING


def _ref(manip, length):
    s, f = manip.shape
    z3 = wp.zeros((s, f, 2), dtype=wp.vec3)
    z1 = wp.zeros((s, f, 2), dtype=float)
    return dk.ReferenceArrays(keypoints=z3, wrist_rot=wp.zeros((s, f), dtype=wp.quat),
                              obj_pose=wp.zeros((s, f), dtype=wp.transform), surf_vec=z3, surf_dist=z1,
                              contact=wp.zeros((s, f, 2), dtype=float), manip=wp.array(manip, dtype=wp.int32),
                              length=wp.array(length, dtype=wp.int32))


def oracle(errors, seq, frame, env, manip, length, diverged, enabled, count, patience):
    n = seq.shape[0]
    done, tout, crit = np.zeros(n, int), np.zeros(n, int), np.zeros((n, 7), int)
    count = count.copy()
    for w in range(n):
        s = seq[w]
        f = min(max(frame[w], 0), length[s] - 1)
        bad = diverged[w] != 0 or not np.all(np.isfinite(errors[w]))
        for c in range(4):
            crit[w, c] = int(not bad and enabled[c] and errors[w, c] > env[s, f, c])
        count[w] = count[w] + 1 if (manip[s, f] and errors[w, 4] > env[s, f, 4] and not bad) else 0
        crit[w, 4] = int(enabled[4] and count[w] >= patience)
        fail = crit[w, :5].any()
        crit[w, 5] = tout[w] = int(not bad and not fail and frame[w] >= length[s] - 1)
        crit[w, 6] = int(bad)
        done[w] = int(bad or fail or tout[w])
        if done[w]:
            count[w] = 0
    return done, tout, crit, count


@pytest.mark.parametrize("seed", [0, 1])
def test_terminations_over_steps(seed):
    rng = np.random.default_rng(seed)
    n, s, f = 4, 2, 12
    manip = (rng.uniform(size=(s, f)) < 0.8).astype(np.int32)
    length = np.array([f, 7], np.int32)
    env = rng.uniform(0.05, 0.2, (s, f, 5)).astype(np.float32)
    env[..., 4] = rng.integers(0, 3, (s, f))  # contact pairs tolerated, scoped per frame
    seq = rng.integers(0, s, n).astype(np.int32)
    frame = np.zeros(n, np.int32)
    enabled = np.array([1, 1, 0, 1, 1], np.int32)
    count = np.zeros(n, np.int32)
    ref = _ref(manip, length)
    count_wp = wp.zeros(n, dtype=wp.int32)
    done, tout, crit = wp.zeros(n, dtype=wp.int32), wp.zeros(n, dtype=wp.int32), wp.zeros((n, 7), dtype=wp.int32)
    fired = np.zeros(7, int)
    for step in range(14):
        errors = rng.uniform(0, 0.1, (n, 5)).astype(np.float32)
        errors[:, 4] = rng.integers(0, 3, n) * (rng.uniform(size=n) < 0.95)  # mostly mismatching
        diverged = (rng.uniform(size=n) < 0.05).astype(np.int32)
        if step == 3:
            errors[0, 1] = np.nan
        dk.compute_terminations(wp.array(errors, dtype=float), wp.array(seq, dtype=wp.int32),
                                wp.array(frame, dtype=wp.int32), wp.array(env, dtype=float), ref,
                                wp.array(diverged, dtype=wp.int32), wp.array(enabled, dtype=wp.int32), count_wp,
                                done, tout, crit, contact_patience=3)
        d0, t0, c0, count = oracle(errors, seq, frame, env, manip, length, diverged, enabled, count, 3)
        np.testing.assert_array_equal(done.numpy(), d0)
        np.testing.assert_array_equal(tout.numpy(), t0)
        np.testing.assert_array_equal(crit.numpy(), c0)
        np.testing.assert_array_equal(count_wp.numpy(), count)
        fired += c0.sum(0)
        frame = np.where(d0 != 0, 0, frame + 1).astype(np.int32)
    assert fired[2] == 0            # criterion III switched off
    assert fired[6] >= 1 and fired[0] + fired[1] + fired[3] > 0


def test_contact_patience_and_all_worlds_done():
    """Ten consecutive mismatching manipulation steps fire V at the 10th; a time-out everywhere at the end."""
    n = 3
    ref = _ref(np.ones((1, 30), np.int32), np.array([30], np.int32))
    env = wp.full((1, 30, 5), 0.5, dtype=float)  # V tolerates 0.5 pairs: one mismatched pair disagrees
    count = wp.zeros(n, dtype=wp.int32)
    done, tout, crit = wp.zeros(n, dtype=wp.int32), wp.zeros(n, dtype=wp.int32), wp.zeros((n, 7), dtype=wp.int32)
    errors = np.zeros((n, 5), np.float32)
    errors[:, 4] = [1.0, 0.0, 1.0]
    seq = wp.zeros(n, dtype=wp.int32)
    args = dict(diverged=wp.zeros(n, dtype=wp.int32), enabled=wp.ones(5, dtype=wp.int32))
    for step in range(10):
        dk.compute_terminations(wp.array(errors, dtype=float), seq, wp.full(n, step, dtype=wp.int32), env, ref,
                                args["diverged"], args["enabled"], count, done, tout, crit)
        want = [1, 0, 1] if step == 9 else [0, 0, 0]
        np.testing.assert_array_equal(done.numpy(), want)
        np.testing.assert_array_equal(crit.numpy()[:, 4], want)
    dk.compute_terminations(wp.array(np.zeros((n, 5), np.float32), dtype=float), seq, wp.full(n, 29, dtype=wp.int32),
                            env, ref, args["diverged"], args["enabled"], count, done, tout, crit)
    np.testing.assert_array_equal(done.numpy(), 1)
    np.testing.assert_array_equal(tout.numpy(), 1)
    np.testing.assert_array_equal(count.numpy(), 0)
