"""dexplore_kernels.camera_noise on CPU against NumPy: dropped pixels and Gaussian depth noise
(rate, mean, spread, independence of the two, keyed on the capture counter), the per-episode
calibration error of the camera pose (spread of the offset and of the rotation, in the camera
frame; masked worlds untouched)."""

import numpy as np
import pytest
import warp as wp
from scipy.spatial.transform import Rotation as R

import dexplore_kernels.camera_noise as dkn

DEV = "cpu"


def _depth(value=0.8, shape=(3, 64, 64)):
    d = np.full(shape, value, np.float32)
    d[:, :4] = 0.0  # no return: stays no return
    return d


def _corrupt(noise, dropout, frame=0, seed=5):
    d = wp.array(_depth(), dtype=wp.float32, device=DEV)
    dkn.corrupt_depth(d, noise, dropout, seed, wp.array([frame], dtype=wp.int32, device=DEV))
    return d.numpy()


def test_dropout_and_noise_follow_their_settings():
    base = _depth()
    ret = base > 0
    drop = _corrupt(0.0, 0.3)
    assert np.all(drop[~ret] == 0.0)
    lost = (drop == 0.0) & ret
    assert abs(lost.sum() / ret.sum() - 0.3) < 0.02
    np.testing.assert_array_equal(drop[ret & ~lost], base[ret & ~lost])  # kept pixels unchanged
    noisy = _corrupt(0.004, 0.0)
    err = (noisy - base)[ret]
    assert np.all(noisy[~ret] == 0.0)
    assert abs(err.mean()) < 2e-4 and abs(err.std() - 0.004) < 2e-4
    # the noise of a kept pixel does not depend on the dropout setting (independent draws)
    both = _corrupt(0.004, 0.3)
    kept = both > 0
    np.testing.assert_array_equal(both[kept], noisy[kept])
    assert abs(((both == 0) & ret).sum() - lost.sum()) == 0  # the same pixels drop
    # keyed on (seed, capture counter): the same draw repeats, another capture draws anew
    np.testing.assert_array_equal(_corrupt(0.004, 0.3), both)
    assert np.abs(_corrupt(0.004, 0.3, frame=1) - both).max() > 1e-3
    assert np.abs(_corrupt(0.004, 0.3, seed=6) - both).max() > 1e-3
    # neighbouring worlds and pixels draw independently
    e = (noisy - base)
    assert abs(np.corrcoef(e[0, 4:].ravel(), e[1, 4:].ravel())[0, 1]) < 0.05
    # a negative depth would be no return
    big = _corrupt(1.0, 0.0)
    assert big.min() == 0.0 and ((big == 0) & ret).any()
    with pytest.raises(ValueError, match="dropout"):
        _corrupt(0.0, 1.0)


def test_pose_jitter_is_a_calibration_error_in_the_camera_frame():
    n = 2000
    rng = np.random.default_rng(0)
    quats = R.random(n, random_state=1).as_quat()
    pos = rng.uniform(-1, 1, (n, 3))
    true = np.concatenate([pos, quats], 1).astype(np.float32)
    mask = np.ones(n, np.int32)
    mask[:10] = 0
    cam = wp.array(true, dtype=wp.transform, device=DEV)
    sentinel = np.tile(np.array([9, 9, 9, 0, 0, 0, 1], np.float32), (n, 1))
    est = wp.array(sentinel, dtype=wp.transform, device=DEV)
    draws = wp.array(np.arange(n, dtype=np.int32) % 7, dtype=wp.int32, device=DEV)
    dkn.jitter_camera_poses(wp.array(mask, dtype=wp.int32, device=DEV), 3, draws, 0.01, 0.02, cam, est)
    e = est.numpy()
    np.testing.assert_array_equal(e[:10], sentinel[:10])  # masked worlds untouched
    e, t = e[10:].astype(np.float64), true[10:].astype(np.float64)
    dp = e[:, :3] - t[:, :3]
    np.testing.assert_allclose(dp.std(0), 0.01, rtol=0.08)
    assert np.abs(dp.mean(0)).max() < 1.5e-3
    # the rotation error in the camera frame: q_true^-1 q_est, an N(0, 0.02^2) axis-angle per axis
    r = (R.from_quat(t[:, 3:]).inv() * R.from_quat(e[:, 3:])).as_rotvec()
    np.testing.assert_allclose(r.std(0), 0.02, rtol=0.08)
    assert np.abs(r.mean(0)).max() < 3e-3
    np.testing.assert_allclose(np.linalg.norm(e[:, 3:], axis=1), 1.0, atol=1e-5)
    # the same draw counter repeats the error, another one draws anew
    est2 = wp.array(sentinel, dtype=wp.transform, device=DEV)
    dkn.jitter_camera_poses(wp.array(mask, dtype=wp.int32, device=DEV), 3, draws, 0.01, 0.02, cam, est2)
    np.testing.assert_array_equal(est2.numpy(), est.numpy())
    draws.assign(wp.array(np.arange(n, dtype=np.int32) % 7 + 1, dtype=wp.int32, device=DEV))
    dkn.jitter_camera_poses(wp.array(mask, dtype=wp.int32, device=DEV), 3, draws, 0.01, 0.02, cam, est2)
    assert np.abs(est2.numpy()[10:, :3] - est.numpy()[10:, :3]).max() > 1e-3
