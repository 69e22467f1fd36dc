"""Frame kernels (keypoints from bodies, per-world body poses and velocities) against scipy/NumPy."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp
from scipy.spatial.transform import Rotation

import dexplore_kernels as dk

wp.config.log_level = wp.LOG_WARNING


def _poses(rng, n):
    return np.concatenate([rng.uniform(-1, 1, (n, 3)), Rotation.random(n, random_state=rng).as_quat()], 1)


def _scene(rng, n=2, per=5):
    body_q = _poses(rng, n * per + 1)       # one extra global body at the end
    body_qd = rng.normal(size=(n * per + 1, 6))
    start = np.arange(n, dtype=np.int32) * per
    return body_q, body_qd, start


def test_keypoints_from_bodies_with_and_without_rotations():
    rng = np.random.default_rng(3)
    body_q, _, start = _scene(rng)
    n = len(start)
    kp_body = np.array([0, 3, 3, 4], np.int32)
    kp_off = rng.normal(0, 0.05, (4, 3))
    args = (wp.array(body_q, dtype=wp.transform), wp.array(start, dtype=wp.int32), wp.array(kp_body, dtype=wp.int32),
            wp.array(kp_off, dtype=wp.vec3))
    pos, rot = wp.zeros((n, 4), dtype=wp.vec3), wp.zeros((n, 4), dtype=wp.quat)
    dk.keypoints_from_bodies(*args, pos, rot)
    pos_only = wp.zeros((n, 4), dtype=wp.vec3)
    dk.keypoints_from_bodies(*args, pos_only)
    for w in range(n):
        b = body_q[start[w] + kp_body]
        want = Rotation.from_quat(b[:, 3:]).apply(kp_off) + b[:, :3]
        np.testing.assert_allclose(pos.numpy()[w], want, atol=1e-6)
        np.testing.assert_allclose(rot.numpy()[w], b[:, 3:], atol=1e-7)
    np.testing.assert_array_equal(pos_only.numpy(), pos.numpy())
    with pytest.raises(dk.KernelArgumentError, match="kp_rot: expected shape"):
        dk.keypoints_from_bodies(*args, pos, wp.zeros((n, 3), dtype=wp.quat))


def test_world_bodies_and_body_poses():
    rng = np.random.default_rng(4)
    body_q, body_qd, start = _scene(rng)
    n = len(start)
    bq, bws = wp.array(body_q, dtype=wp.transform), wp.array(start, dtype=wp.int32)
    pose, vel = wp.zeros(n, dtype=wp.transform), wp.zeros(n, dtype=wp.spatial_vector)
    dk.world_bodies(bq, wp.array(body_qd, dtype=wp.spatial_vector), bws, 2, pose, vel)
    np.testing.assert_allclose(pose.numpy(), body_q[start + 2], atol=1e-7)
    np.testing.assert_allclose(vel.numpy(), body_qd[start + 2], atol=1e-7)
    # body_poses into a (N, B, 7) float buffer seen as (N, B) transforms, as the world does
    bodies = np.array([4, 0, 2], np.int32)
    flat = wp.zeros((n, 3, 7), dtype=float)
    view = wp.array(ptr=flat.ptr, dtype=wp.transform, shape=(n, 3), device=flat.device, copy=False)
    dk.body_poses(bq, bws, wp.array(bodies, dtype=wp.int32), view)
    np.testing.assert_allclose(flat.numpy(), body_q[start[:, None] + bodies[None]], atol=1e-7)
    with pytest.raises(dk.KernelArgumentError, match="pose: expected shape"):
        dk.body_poses(bq, bws, wp.array(bodies, dtype=wp.int32), wp.zeros((n, 2), dtype=wp.transform))
