"""Frame kernels (root canonicalization, keypoints from bodies, gathers) against scipy/NumPy."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp
from scipy.spatial.transform import Rotation

import dexplore_kernels as dk

wp.config.log_level = wp.LOG_WARNING


def _poses(rng, n):
    return np.concatenate([rng.uniform(-1, 1, (n, 3)), Rotation.random(n, random_state=rng).as_quat()], 1)


def _heading(quat):
    fwd = Rotation.from_quat(quat).apply([1.0, 0.0, 0.0])
    return Rotation.from_euler("z", np.arctan2(fwd[:, 1], fwd[:, 0])[:, None])


@pytest.mark.parametrize("heading_only", [False, True])
def test_points_vectors_rotations_to_root(heading_only):
    rng = np.random.default_rng(int(heading_only))
    n, k = 3, 4
    root = _poses(rng, n)
    pts = rng.normal(size=(n, k, 3))
    rots = Rotation.random(n * k, random_state=rng).as_quat().reshape(n, k, 4)
    R = _heading(root[:, 3:]) if heading_only else Rotation.from_quat(root[:, 3:])
    out_p, out_v, out_q = (wp.zeros((n, k), dtype=wp.vec3), wp.zeros((n, k), dtype=wp.vec3),
                           wp.zeros((n, k), dtype=wp.quat))
    root_wp = wp.array(root, dtype=wp.transform)
    dk.points_to_root(wp.array(pts, dtype=wp.vec3), root_wp, out_p, heading_only)
    dk.vectors_to_root(wp.array(pts, dtype=wp.vec3), root_wp, out_v, heading_only)
    dk.rotations_to_root(wp.array(rots, dtype=wp.quat), root_wp, out_q, heading_only)
    for w in range(n):
        np.testing.assert_allclose(out_p.numpy()[w], R[w].inv().apply(pts[w] - root[w, :3]), atol=1e-5)
        np.testing.assert_allclose(out_v.numpy()[w], R[w].inv().apply(pts[w]), atol=1e-5)
        want = (R[w].inv() * Rotation.from_quat(rots[w])).as_matrix()
        np.testing.assert_allclose(Rotation.from_quat(out_q.numpy()[w]).as_matrix(), want, atol=1e-5)


def test_keypoints_world_bodies_and_gather():
    rng = np.random.default_rng(3)
    n, per = 2, 5
    body_q = _poses(rng, n * per + 1)       # one extra global body at the end
    body_qd = rng.normal(size=(n * per + 1, 6))
    start = np.arange(n, dtype=np.int32) * per
    kp_body = np.array([0, 3, 3, 4], np.int32)
    kp_off = rng.normal(0, 0.05, (4, 3))
    pos, rot = wp.zeros((n, 4), dtype=wp.vec3), wp.zeros((n, 4), dtype=wp.quat)
    dk.keypoints_from_bodies(wp.array(body_q, dtype=wp.transform), wp.array(start, dtype=wp.int32),
                             wp.array(kp_body, dtype=wp.int32), wp.array(kp_off, dtype=wp.vec3), pos, rot)
    for w in range(n):
        b = body_q[start[w] + kp_body]
        want = Rotation.from_quat(b[:, 3:]).apply(kp_off) + b[:, :3]
        np.testing.assert_allclose(pos.numpy()[w], want, atol=1e-6)
        np.testing.assert_allclose(rot.numpy()[w], b[:, 3:], atol=1e-7)
    pose, vel = wp.zeros(n, dtype=wp.transform), wp.zeros(n, dtype=wp.spatial_vector)
    dk.world_bodies(wp.array(body_q, dtype=wp.transform), wp.array(body_qd, dtype=wp.spatial_vector),
                    wp.array(start, dtype=wp.int32), 2, pose, vel)
    np.testing.assert_allclose(pose.numpy(), body_q[start + 2], atol=1e-7)
    np.testing.assert_allclose(vel.numpy(), body_qd[start + 2], atol=1e-7)
    idx = np.array([3, 0], np.int32)
    g = wp.zeros((n, 2), dtype=wp.vec3)
    dk.gather_points(pos, wp.array(idx, dtype=wp.int32), g)
    np.testing.assert_array_equal(g.numpy(), pos.numpy()[:, idx])
