"""World keys of the camera's random numbers (CPU): worlds with the same key draw the same camera
pose, calibration error, depth noise and point noise; no keys is the same as keying every world
by its index; other keys draw anew."""

import numpy as np
import pytest
import warp as wp

import dexplore_kernels.camera_noise as dkn
import dexplore_kernels.depth as dkd
from dexplore_kernels.checks import KernelArgumentError

DEV = "cpu"
N = 4
KEYS = np.array([0, 1, 0, 1], np.int32)  # worlds 2 and 3 repeat worlds 0 and 1


def _i32(a):
    return wp.array(np.asarray(a, np.int32), dtype=wp.int32, device=DEV)


def _keyed_like_own(own, keyed):
    """Unkeyed worlds 0 and 2 differ; keyed, 2 and 3 repeat 0 and 1, which draw as unkeyed."""
    assert np.abs(own[0] - own[2]).max() > 1e-4
    np.testing.assert_array_equal(keyed[2:], keyed[:2])
    np.testing.assert_array_equal(keyed[:2], own[:2])


def _poses(keys, draws=(0, 0, 0, 0)):
    pose, sph = wp.zeros(N, dtype=wp.transform, device=DEV), wp.zeros(N, dtype=wp.vec3, device=DEV)
    dkd.sample_camera_poses(_i32(np.ones(N)), 3, _i32(draws), (0.5, 0.8), (0.5, 1.2), (-np.pi, np.pi),
                            (0.0, 0.0, 0.1), pose, sph, keys=None if keys is None else _i32(keys))
    return pose.numpy(), sph.numpy()


def test_camera_poses_follow_the_world_keys():
    own, _ = _poses(None)
    assert np.abs(own[0] - own[2]).max() > 1e-3 and np.abs(own[1] - own[3]).max() > 1e-3
    np.testing.assert_array_equal(_poses(np.arange(N))[0], own)  # no keys = keyed by index
    keyed, sph = _poses(KEYS)
    np.testing.assert_array_equal(keyed[2:], keyed[:2])
    np.testing.assert_array_equal(keyed[:2], own[:2])
    # the draw counter still re-draws within a key
    later, _ = _poses(KEYS, draws=(1, 1, 1, 1))
    assert np.abs(later[0] - keyed[0]).max() > 1e-3
    np.testing.assert_array_equal(later[2:], later[:2])


def test_pose_jitter_follows_the_world_keys():
    true = np.tile(np.array([0.1, 0.2, 0.5, 0, 0, 0, 1], np.float32), (N, 1))

    def est(keys):
        out = wp.zeros(N, dtype=wp.transform, device=DEV)
        dkn.jitter_camera_poses(_i32(np.ones(N)), 3, _i32(np.zeros(N)), 0.01, 0.02,
                                wp.array(true, dtype=wp.transform, device=DEV), out,
                                keys=None if keys is None else _i32(keys))
        return out.numpy()

    own, keyed = est(None), est(KEYS)
    _keyed_like_own(own, keyed)


def test_depth_and_point_noise_follow_the_world_keys():
    h, wd = 6, 8
    base = np.full((N, h, wd), 0.7, np.float32)

    def corrupted(keys):
        d = wp.array(base, dtype=wp.float32, device=DEV)
        dkn.corrupt_depth(d, 0.005, 0.2, 5, _i32([0]), keys=None if keys is None else _i32(keys))
        return d.numpy()

    own, keyed = corrupted(None), corrupted(KEYS)
    _keyed_like_own(own, keyed)

    fx = fy = 10.0
    shape = np.ones((N, h, wd), np.uint32)  # every pixel sees the object
    labels = np.array([0, dkd.LABEL_OBJECT], np.int32)
    pose = np.tile(np.array([0, 0, 1, 0, 0, 0, 1], np.float32), (N, 1))

    def points(keys):
        cp = wp.zeros((N, h * wd), dtype=wp.vec3, device=DEV)
        cl = wp.zeros((N, h * wd), dtype=wp.int32, device=DEV)
        dkd.depth_to_points(wp.array(base, dtype=float, device=DEV), wp.array(shape, dtype=wp.uint32, device=DEV),
                            wp.array(labels, dtype=wp.int32, device=DEV), wp.array(pose, dtype=wp.transform, device=DEV),
                            (fx, fy, wd / 2, h / 2), 0.01, 5, _i32([0]), cp, cl,
                            keys=None if keys is None else _i32(keys))
        return cp.numpy()

    own, keyed = points(None), points(KEYS)
    _keyed_like_own(own, keyed)


def test_keys_of_the_wrong_shape_or_type_are_refused():
    pose, sph = wp.zeros(N, dtype=wp.transform, device=DEV), wp.zeros(N, dtype=wp.vec3, device=DEV)
    with pytest.raises(KernelArgumentError, match="keys"):
        dkd.sample_camera_poses(_i32(np.ones(N)), 3, _i32(np.zeros(N)), (0.5, 0.8), (0.5, 1.2), (-1, 1),
                                (0, 0, 0), pose, sph, keys=_i32([0, 1]))
    with pytest.raises(KernelArgumentError, match="keys"):
        dkn.corrupt_depth(wp.zeros((N, 2, 2), dtype=wp.float32, device=DEV), 0.0, 0.0, 1, _i32([0]),
                          keys=wp.zeros(N, dtype=wp.float32, device=DEV))
