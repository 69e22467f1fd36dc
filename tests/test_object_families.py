"""Family objects: deterministic geometry (digests equal across processes), closed centred
solids of human scale, hull sets that cover the solid and stay on it, loading by name
without CoACD, and the library left as it was."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from dexplore.assets import convex
from dexplore.assets.object_families import (
    FAMILIES,
    FAMILY_OBJECTS,
    UNSEEN_OBJECTS,
    family_digest,
    family_hulls,
    family_mesh,
    family_object_names,
)
from dexplore.assets.objects import FAMILY_SOURCE, known_object_names, load_object, object_mesh, object_names

NAMES = family_object_names()


def _centroid_oracle(mesh: trimesh.Trimesh) -> np.ndarray:
    tri = mesh.vertices[mesh.faces]
    vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
    return (vol[:, None] * tri.sum(axis=1) / 4.0).sum(axis=0) / vol.sum()


def _winding(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Generalised winding number of each point (P,) with respect to a closed surface: 1
    inside, 0 outside (solid angles of every triangle, Van Oosterom and Strackee)."""
    tri = mesh.vertices[mesh.faces][None] - points[:, None, None, :]
    a, b, c = tri[..., 0, :], tri[..., 1, :], tri[..., 2, :]
    la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
    dot = lambda x, y: np.einsum("pfi,pfi->pf", x, y)  # noqa: E731
    det = dot(a, np.cross(b, c))
    den = la * lb * lc + dot(a, b) * lc + dot(b, c) * la + dot(c, a) * lb
    return np.arctan2(det, den).sum(-1) / (2.0 * np.pi)


def _inside_hull(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, tol: float) -> np.ndarray:
    """Whether each point lies within ``tol`` [m] of the inside of a convex hull (every face
    plane, outward normals from the winding)."""
    tri = vertices[faces].astype(np.float64)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    height = np.einsum("pfi,fi->pf", points[:, None, :] - tri[None, :, 0], normal)
    return (height <= tol).all(axis=1)


def test_families_cover_the_shapes_asked_for():
    assert len(NAMES) >= 40 and len(set(NAMES)) == len(NAMES)
    assert not set(NAMES) & set(object_names())
    assert {"box", "cylinder", "capsule", "ellipsoid", "bottle", "mug", "rod", "hammer"} <= set(FAMILIES)
    assert {o.family for o in FAMILY_OBJECTS.values()} == set(FAMILIES)
    # one held-out object per family, each a family object
    assert sorted(FAMILY_OBJECTS[n].family for n in UNSEEN_OBJECTS) == sorted(FAMILIES)
    assert known_object_names() == object_names() + NAMES
    assert len(object_names()) == 15


def test_geometry_is_the_same_in_another_process():
    here = {name: family_digest(name) for name in NAMES}
    code = ("import json; from dexplore.assets.object_families import family_digest, family_object_names;"
            "print(json.dumps({n: family_digest(n) for n in family_object_names()}))")
    there = json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                      check=True).stdout)
    assert there == here
    assert len(set(here.values())) == len(here)


@pytest.mark.parametrize("name", NAMES)
def test_family_object_is_a_centred_solid_covered_by_its_hulls(name):
    mesh = family_mesh(name)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 1e-6
    assert 0.04 <= mesh.extents.max() <= 0.34 and mesh.extents.min() >= 0.002
    np.testing.assert_allclose(_centroid_oracle(mesh), 0.0, atol=1e-8)
    hulls = family_hulls(name)
    assert 1 <= len(hulls) <= 20
    for v, f in hulls:
        hm = trimesh.Trimesh(v.astype(np.float64), f, process=False)
        assert v.dtype == np.float32 and f.dtype == np.int32 and hm.volume > 0  # outward
        # each hull's corners lie on the surface: no piece reaches past the object
        assert trimesh.proximity.closest_point(mesh, hm.vertices)[1].max() < 1e-6
        # and its faces stay within 3 mm of the solid (a cup's wall sectors bulge inward)
        pts = trimesh.sample.sample_surface(hm, 30, seed=1)[0]
        outside = _winding(mesh, pts) < 0.5
        if outside.any():
            assert trimesh.proximity.closest_point(mesh, pts[outside])[1].max() < 0.003
    # the hulls cover the solid: surface points and inside points lie in some hull
    surface = trimesh.sample.sample_surface(mesh, 600, seed=0)[0]
    rng = np.random.default_rng(0)
    box = rng.uniform(mesh.bounds[0], mesh.bounds[1], size=(300, 3))
    inside = box[_winding(mesh, box) > 0.5]
    assert len(inside) >= 10
    for points, tol in ((surface, 0.0015), (inside, 1e-6)):
        covered = np.zeros(len(points), bool)
        for v, f in hulls:
            covered |= _inside_hull(points, v, f, tol)
        assert covered.all(), f"{(~covered).sum()} of {len(points)} points in no hull"


def test_family_objects_load_by_name_without_coacd():
    calls = convex.COACD_CALLS
    name = "mug_r040_h090"
    asset = load_object(name)
    assert asset.source == FAMILY_SOURCE and asset.name == name
    assert len(asset.hulls) == len(family_hulls(name)) == 17  # floor, 12 wall sectors, 4 handle pieces
    assert asset.rest_height == pytest.approx(-asset.mesh.bounds[0, 2])
    np.testing.assert_array_equal(object_mesh(name).vertices, asset.mesh.vertices)
    assert convex.COACD_CALLS == calls
    with pytest.raises(KeyError):
        family_mesh("mug_r999_h999")
