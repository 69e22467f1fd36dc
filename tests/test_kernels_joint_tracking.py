"""The strict tracker's kernels against NumPy oracles: the joint-tracking reward and the
observation part of its joint and root targets."""

from __future__ import annotations

import numpy as np
import pytest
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


def _strict_oracle(seq, frame, q, root, ref_q, ref_root, length, horizons, heading_only):
    """Per world, per horizon k: q_hat - q, then R^T (p_hat - t), frames clamped to the sequence."""
    from scipy.spatial.transform import Rotation

    rows = []
    for w in range(len(seq)):
        t, rq = root[w, :3], Rotation.from_quat(root[w, 3:])
        if heading_only:
            fwd = rq.apply([1.0, 0, 0])
            rq = Rotation.from_euler("z", np.arctan2(fwd[1], fwd[0]))
        s, parts = seq[w], []
        for k in horizons:
            f = min(max(frame[w] + k, 0), length[s] - 1)
            parts += [ref_q[s, f] - q[w], rq.inv().apply(ref_root[s, f, :3] - t)]
        rows.append(np.concatenate(parts))
    return np.stack(rows)


@pytest.mark.parametrize("heading_only", [False, True])
def test_strict_observations_match_numpy(heading_only):
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(3 + heading_only)
    n, s, f, j, start, extra = 4, 2, 9, 5, 7, 2
    horizons = np.array([1, 2, 4, 8], np.int32)
    seq = np.array([0, 1, 1, 0], np.int32)
    frame = np.array([0, 2, 6, 7], np.int32)  # frame + horizon runs past both sequences' ends
    length = np.array([9, 5], np.int32)
    q = rng.normal(size=(n, j)).astype(np.float32)
    root = np.concatenate([rng.normal(size=(n, 3)), Rotation.random(n, random_state=1).as_quat()], 1).astype(np.float32)
    ref_q = rng.normal(size=(s, f, j)).astype(np.float32)
    ref_root = np.concatenate([rng.normal(size=(s, f, 3)), Rotation.random(s * f, random_state=2).as_quat().reshape(s, f, 4)],
                              2).astype(np.float32)
    width = start + len(horizons) * (j + 3) + extra
    before = rng.normal(size=(n, width)).astype(np.float32)
    with wp.ScopedDevice("cpu"):
        obs = wp.array(before, dtype=float)
        dk.build_strict_observations(wp.array(seq, dtype=wp.int32), wp.array(frame, dtype=wp.int32),
                                     wp.array(q, dtype=float), wp.array(root, dtype=wp.transform),
                                     wp.array(ref_q, dtype=float), wp.array(ref_root, dtype=float),
                                     wp.array(length, dtype=wp.int32), wp.array(horizons, dtype=wp.int32), obs, start,
                                     heading_only=heading_only)
    got = obs.numpy()
    want = _strict_oracle(seq, frame, q, root, ref_q, ref_root, length, horizons, heading_only)
    np.testing.assert_allclose(got[:, start:width - extra], want, atol=2e-5)
    # the columns around the strict part (the main row, anything after) are left alone
    np.testing.assert_array_equal(got[:, :start], before[:, :start])
    np.testing.assert_array_equal(got[:, width - extra:], before[:, width - extra:])
    layout = dk.strict_observation_layout(j, horizons, start)
    assert layout[0] == ("strict0/joint_delta", start, j) and layout[1] == ("strict0/root_pos_delta", start + j, 3)
    assert layout[-1][1] + layout[-1][2] == width - extra


def test_strict_observations_refuse_a_short_row():
    with wp.ScopedDevice("cpu"):
        z = lambda *shape, dtype=float: wp.zeros(shape, dtype=dtype)
        with pytest.raises(dk.KernelArgumentError, match="the strict part needs 3 \\+ 2 x \\(4 \\+ 3\\)"):
            dk.build_strict_observations(z(2, dtype=wp.int32), z(2, dtype=wp.int32), z(2, 4), z(2, dtype=wp.transform),
                                         z(1, 5, 4), z(1, 5, 7), z(1, dtype=wp.int32),
                                         wp.array([1, 2], dtype=wp.int32), z(2, 16), 3)
