"""Per-world joint gathers, the divergence guard and world masks against NumPy."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

import dexplore_kernels as dk

wp.config.log_level = wp.LOG_WARNING


def test_gather_joints():
    rng = np.random.default_rng(0)
    n, nq, nqd = 3, 9, 8
    q, qd = rng.normal(size=n * nq).astype(np.float32), rng.normal(size=n * nqd).astype(np.float32)
    idx = np.array([7, 6, 2], np.int32)
    out_q, out_qd = wp.zeros((n, 3), dtype=float), wp.zeros((n, 3), dtype=float)
    dk.gather_joints(wp.array(q, dtype=float), wp.array(qd, dtype=float), nq, nqd, wp.array(idx, dtype=wp.int32),
                     out_q, out_qd)
    np.testing.assert_array_equal(out_q.numpy(), q.reshape(n, nq)[:, idx])
    np.testing.assert_array_equal(out_qd.numpy(), qd.reshape(n, nqd)[:, idx])
    with pytest.raises(dk.KernelArgumentError, match="joint_q: expected shape"):
        dk.gather_joints(wp.array(q[:-1], dtype=float), wp.array(qd, dtype=float), nq, nqd,
                         wp.array(idx, dtype=wp.int32), out_q, out_qd)


def test_check_divergence_flags_parks_and_is_sticky():
    n, nq, nqd, loose = 5, 8, 7, 3
    rng = np.random.default_rng(1)
    q = rng.uniform(-1, 1, (n, nq)).astype(np.float32)
    qd = rng.uniform(-1, 1, (n, nqd)).astype(np.float32)
    q[1, 0] = np.nan                   # NaN coordinate
    q[2, loose + 1] = 50.0             # a loose coordinate within 100 x max_abs_q: fine
    q[3, loose + 3] = 50.0             # the first strict coordinate after the loose ones: flagged
    qd[4, 2] = 1e4                     # velocity over its bound
    default = rng.uniform(-1, 1, (n, nq)).astype(np.float32)
    diverged = np.array([0, 0, 0, 0, 0], np.int32)
    warm = rng.normal(size=(n, 4)).astype(np.float32)
    a_q, a_qd, a_warm = wp.array(q.ravel(), dtype=float), wp.array(qd.ravel(), dtype=float), wp.array(warm, dtype=float)
    a_div = wp.array(diverged, dtype=wp.int32)
    args = (a_q, a_qd, wp.array(default.ravel(), dtype=float), nq, nqd, loose, 10.0, 100.0, a_div, a_warm)
    dk.check_divergence(*args)
    bad = np.array([False, True, False, True, True])
    np.testing.assert_array_equal(a_div.numpy(), bad.astype(np.int32))
    got_q, got_qd, got_w = a_q.numpy().reshape(n, nq), a_qd.numpy().reshape(n, nqd), a_warm.numpy()
    np.testing.assert_array_equal(got_q[bad], default[bad])
    np.testing.assert_array_equal(got_q[~bad], q[~bad])
    assert np.all(got_qd[bad] == 0) and np.all(got_w[bad] == 0)
    np.testing.assert_array_equal(got_qd[~bad], qd[~bad])
    np.testing.assert_array_equal(got_w[~bad], warm[~bad])
    # sticky: a flagged world stays flagged (and parked) although its state is now finite
    a_q.assign(q.ravel() * 0)
    dk.check_divergence(*args)
    np.testing.assert_array_equal(a_div.numpy(), bad.astype(np.int32))
    np.testing.assert_array_equal(a_q.numpy().reshape(n, nq)[bad], default[bad])


def test_world_flags_to_masks():
    flag = wp.array([1, 0, 1], dtype=wp.int32)
    item_world = np.array([0, 0, 1, 2, -1], np.int32)
    mask = wp.zeros(5, dtype=wp.bool)
    dk.world_flags_to_mask(flag, wp.array(item_world, dtype=wp.int32), mask)
    np.testing.assert_array_equal(mask.numpy(), [True, True, False, True, False])
    g = wp.zeros(4, dtype=wp.bool)
    dk.world_flags_to_global_mask(flag, g)
    np.testing.assert_array_equal(g.numpy(), [True, False, True, False])
    with pytest.raises(dk.KernelArgumentError, match=r"mask: expected shape \(4,\)"):
        dk.world_flags_to_global_mask(flag, wp.zeros(3, dtype=wp.bool))
