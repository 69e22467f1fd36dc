"""Nearest-surface kernels against a brute-force NumPy point-triangle oracle."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
import warp as wp
from scipy.spatial.transform import Rotation

import dexplore_kernels as dk

wp.config.log_level = wp.LOG_WARNING


def closest_on_triangles(p, tri):
    """Closest point to p (3,) on each triangle (T, 3, 3): Ericson's region test, vectorized."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = (ab * ap).sum(1), (ac * ap).sum(1)
    bp = p - b
    d3, d4 = (ab * bp).sum(1), (ac * bp).sum(1)
    cp = p - c
    d5, d6 = (ab * cp).sum(1), (ac * cp).sum(1)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    denom = va + vb + vc
    with np.errstate(divide="ignore", invalid="ignore"):
        v = vb / denom
        w = vc / denom
        out = a + ab * v[:, None] + ac * w[:, None]  # interior
        # edge regions
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        t = d1 / (d1 - d3)
        out[m] = (a + ab * t[:, None])[m]
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        t = d2 / (d2 - d6)
        out[m] = (a + ac * t[:, None])[m]
        m = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        out[m] = (b + (c - b) * t[:, None])[m]
    # vertex regions last (they take precedence)
    out[(d1 <= 0) & (d2 <= 0)] = a[(d1 <= 0) & (d2 <= 0)]
    m = (d3 >= 0) & (d4 <= d3)
    out[m] = b[m]
    m = (d6 >= 0) & (d5 <= d6)
    out[m] = c[m]
    return out


def nearest_oracle(p, verts, faces):
    """(vector to nearest surface point, distance) by brute force over all triangles."""
    q = closest_on_triangles(p, verts[faces])
    d = np.linalg.norm(q - p, axis=1)
    i = int(np.argmin(d))
    return q[i] - p, d[i]


@pytest.fixture(scope="module")
def meshes():
    box = trimesh.creation.box(extents=(0.10, 0.06, 0.04))
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    out = []
    for tm in (box, sphere):
        v = np.asarray(tm.vertices, np.float32)
        f = np.asarray(tm.faces, np.int32)
        m = wp.Mesh(points=wp.array(v, dtype=wp.vec3), indices=wp.array(f.flatten(), dtype=wp.int32))
        out.append((v.astype(np.float64), f, m, tm))
    return out


def random_poses(rng, n):
    pos = rng.uniform(-0.3, 0.3, (n, 3))
    quat = Rotation.random(n, random_state=rng).as_quat()  # xyzw
    return pos, quat


@pytest.mark.parametrize("n,k", [(1, 1), (3, 5)])
@pytest.mark.parametrize("signed", [False, True])
def test_surface_vectors_random(meshes, n, k, signed):
    rng = np.random.default_rng(n * 10 + k + signed)
    pos, quat = random_poses(rng, n)
    scale = rng.uniform(0.5, 2.0, n)
    obj_index = rng.integers(0, 2, n)
    max_dist = 0.12
    # query points: around each object (some inside, some beyond max_dist)
    local = rng.uniform(-0.15, 0.15, (n, k, 3))
    rot = Rotation.from_quat(quat)
    pts = np.stack([rot[w].apply(local[w] * scale[w]) + pos[w] for w in range(n)])
    ids = wp.array([m[2].id for m in meshes], dtype=wp.uint64)
    vec, dist = wp.zeros((n, k), dtype=wp.vec3), wp.zeros((n, k), dtype=float)
    dk.surface_vectors(wp.array(pts, dtype=wp.vec3), wp.array(obj_index, dtype=wp.int32), ids,
                       wp.array(np.concatenate([pos, quat], 1), dtype=wp.transform),
                       wp.array(scale, dtype=float), max_dist, vec, dist, signed=signed)
    got_v, got_d = vec.numpy(), dist.numpy()
    for w in range(n):
        verts, faces, _, tm = meshes[obj_index[w]]
        world_verts = rot[w].apply(verts * scale[w]) + pos[w]
        for j in range(k):
            v, d = nearest_oracle(pts[w, j], world_verts, faces)
            if d >= max_dist:  # no surface in reach: max_dist toward the object's origin
                to_origin = pos[w] - pts[w, j]
                np.testing.assert_allclose(got_v[w, j], max_dist * to_origin / np.linalg.norm(to_origin), atol=2e-6)
                assert got_d[w, j] == pytest.approx(max_dist)
                continue
            np.testing.assert_allclose(got_v[w, j], v, atol=2e-6)
            sign = 1.0
            if signed and tm.contains(local[w, j][None])[0]:
                sign = -1.0
            assert got_d[w, j] == pytest.approx(sign * d, abs=2e-6)


def test_surface_vectors_mask_updates_only_masked_rows(meshes):
    rng = np.random.default_rng(5)
    n, k = 4, 3
    pos, quat = random_poses(rng, n)
    pts = wp.array(pos[:, None, :] + rng.uniform(-0.08, 0.08, (n, k, 3)), dtype=wp.vec3)
    args = (pts, wp.array(rng.integers(0, 2, n), dtype=wp.int32), wp.array([m[2].id for m in meshes], dtype=wp.uint64),
            wp.array(np.concatenate([pos, quat], 1), dtype=wp.transform), wp.ones(n, dtype=float), 0.2)
    full_v, full_d = wp.zeros((n, k), dtype=wp.vec3), wp.zeros((n, k), dtype=float)
    dk.surface_vectors(*args, full_v, full_d)
    vec = wp.array(np.full((n, k, 3), 7.0), dtype=wp.vec3)
    dist = wp.array(np.full((n, k), 7.0), dtype=float)
    dk.surface_vectors(*args, vec, dist, mask=wp.array([0, 1, 0, 1], dtype=wp.int32))
    for w, on in enumerate([0, 1, 0, 1]):
        if on:
            np.testing.assert_array_equal(vec.numpy()[w], full_v.numpy()[w])
            np.testing.assert_array_equal(dist.numpy()[w], full_d.numpy()[w])
        else:
            assert np.all(vec.numpy()[w] == 7.0) and np.all(dist.numpy()[w] == 7.0)
    with pytest.raises(dk.KernelArgumentError, match="mask"):
        dk.surface_vectors(*args, vec, dist, mask=wp.zeros(n + 1, dtype=wp.int32))


def test_surface_edge_cases(meshes):
    """Inside (signed), exactly on a face, beyond max_dist, in one launch on the box."""
    pts = np.array([[[0.0, 0.0, 0.0], [0.05, 0.01, 0.0], [0.3, 0.0, 0.0], [0.0, 0.0, 0.03]]])
    # box half extents (0.05, 0.03, 0.02): centre is 0.02 from the z faces; (0.05, .01, 0) lies on
    # the +x face; (0.3, 0, 0) is 0.25 away; (0, 0, 0.03) is 1 cm above the top face.
    ids = wp.array([meshes[0][2].id], dtype=wp.uint64)
    vec, dist = wp.zeros((1, 4), dtype=wp.vec3), wp.zeros((1, 4), dtype=float)
    dk.surface_vectors(wp.array(pts, dtype=wp.vec3), wp.zeros(1, dtype=wp.int32), ids,
                       wp.array([[0, 0, 0, 0, 0, 0, 1]], dtype=wp.transform), wp.ones(1, dtype=float), 0.1, vec,
                       dist, signed=True)
    d, v = dist.numpy()[0], vec.numpy()[0]
    assert d[0] == pytest.approx(-0.02, abs=1e-6)
    assert abs(v[0][2]) == pytest.approx(0.02, abs=1e-6)
    assert abs(d[1]) < 1e-6 and np.linalg.norm(v[1]) < 1e-6
    assert d[2] == pytest.approx(0.1)  # out of reach: max_dist toward the box's origin
    np.testing.assert_allclose(v[2], [-0.1, 0, 0], atol=1e-6)
    assert d[3] == pytest.approx(0.01, abs=1e-6)
    np.testing.assert_allclose(v[3], [0, 0, -0.01], atol=1e-6)


def test_surface_vectors_frames_matches_oracle(meshes):
    rng = np.random.default_rng(7)
    f_count, k = 4, 3
    pos, quat = random_poses(rng, f_count)
    rot = Rotation.from_quat(quat)
    local = rng.uniform(-0.08, 0.08, (f_count, k, 3))
    pts = np.stack([rot[f].apply(local[f] * 1.5) + pos[f] for f in range(f_count)])
    verts, faces, mesh, _ = meshes[1]
    vec, dist = wp.zeros((f_count, k), dtype=wp.vec3), wp.zeros((f_count, k), dtype=float)
    dk.surface_vectors_frames(wp.array(pts, dtype=wp.vec3), mesh.id,
                              wp.array(np.concatenate([pos, quat], 1), dtype=wp.transform), 1.0, vec, dist, scale=1.5)
    for f in range(f_count):
        wv = rot[f].apply(verts * 1.5) + pos[f]
        for j in range(k):
            v, d = nearest_oracle(pts[f, j], wv, faces)
            np.testing.assert_allclose(vec.numpy()[f, j], v, atol=2e-6)
            assert dist.numpy()[f, j] == pytest.approx(d, abs=2e-6)


def test_surface_rejects_bad_shapes(meshes):
    ids = wp.array([meshes[0][2].id], dtype=wp.uint64)
    with pytest.raises(dk.KernelArgumentError, match="obj_pose"):
        dk.surface_vectors(wp.zeros((2, 3), dtype=wp.vec3), wp.zeros(2, dtype=wp.int32), ids,
                           wp.zeros(3, dtype=wp.transform), wp.ones(2, dtype=float), 0.1,
                           wp.zeros((2, 3), dtype=wp.vec3), wp.zeros((2, 3), dtype=float))
    with pytest.raises(dk.KernelArgumentError, match="dtype"):
        dk.surface_vectors(wp.zeros((2, 3), dtype=wp.vec3), wp.zeros(2, dtype=wp.int64), ids,
                           wp.zeros(2, dtype=wp.transform), wp.ones(2, dtype=float), 0.1,
                           wp.zeros((2, 3), dtype=wp.vec3), wp.zeros((2, 3), dtype=float))
