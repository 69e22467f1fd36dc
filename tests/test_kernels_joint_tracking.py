"""The strict tracker's joint-tracking kernel against a NumPy oracle."""

from __future__ import annotations

import numpy as np
import warp as wp

import dexplore_kernels as dk

wp.config.log_level = wp.LOG_WARNING


def test_joint_tracking_matches_numpy():
    rng = np.random.default_rng(0)
    n, s, f, j = 5, 2, 7, 6
    seq = np.array([0, 1, 1, 0, 1], np.int32)
    frame = np.array([0, 3, 9, 6, -1], np.int32)  # 9 and -1 are clamped to the sequence
    length = np.array([7, 5], np.int32)
    q = rng.normal(size=(n, j)).astype(np.float32)
    ref = rng.normal(size=(s, f, j)).astype(np.float32)
    base = rng.uniform(size=n).astype(np.float32)
    with wp.ScopedDevice("cpu"):
        reward, err = wp.array(base, dtype=float), wp.zeros(n, dtype=float)
        dk.joint_tracking_reward(wp.array(seq, dtype=wp.int32), wp.array(frame, dtype=wp.int32),
                                 wp.array(q, dtype=float), wp.array(ref, dtype=float),
                                 wp.array(length, dtype=wp.int32), 0.3, 2.0, reward, err)
    fc = np.clip(frame, 0, length[seq] - 1)
    e2 = ((q - ref[seq, fc]) ** 2).mean(1)
    np.testing.assert_allclose(err.numpy(), np.sqrt(e2), rtol=1e-5)
    np.testing.assert_allclose(reward.numpy(), base + 0.3 * np.exp(-2.0 * e2), rtol=1e-5)
