"""The object library: geometry checks on every object, its shipped meshes and hulls."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from dexplore.assets import convex
from dexplore.assets.meshes import MeshError
from dexplore.assets.objects import (
    LIBRARY_SOURCE,
    load_object,
    object_library,
    object_mesh,
    object_names,
    object_summary,
)

NAMES = object_names()

# GRAB-like sizes: largest extent [m] of each object, (low, high).
SIZE_BOUNDS = {
    "mug": (0.09, 0.14), "bottle": (0.18, 0.26), "cylinder": (0.10, 0.15), "box": (0.05, 0.12),
    "sphere": (0.05, 0.09), "torus": (0.08, 0.13), "plate": (0.18, 0.28), "knife": (0.18, 0.25),
    "hammer": (0.22, 0.32), "banana": (0.16, 0.24), "cup": (0.08, 0.12),
    "wine_glass": (0.15, 0.23), "apple": (0.06, 0.10), "flashlight": (0.14, 0.22),
    "toothpaste": (0.14, 0.20),
}
LYING_FLAT = ("plate", "knife", "hammer", "banana", "flashlight", "toothpaste", "torus")
STANDING = ("mug", "bottle", "cup", "wine_glass", "cylinder")


def _centroid_oracle(mesh: trimesh.Trimesh) -> np.ndarray:
    """Volume centroid by the divergence theorem: signed tetrahedra (0, a, b, c) per face,
    volume det/6, centroid (a+b+c)/4, averaged by volume."""
    tri = mesh.vertices[mesh.faces]
    vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
    return (vol[:, None] * tri.sum(axis=1) / 4.0).sum(axis=0) / vol.sum()


def test_library_names_cover_the_required_shapes():
    required = {"mug", "bottle", "cylinder", "box", "sphere", "torus", "plate", "knife",
                "hammer", "banana", "cup", "wine_glass"}
    assert len(NAMES) >= 12 and len(set(NAMES)) == len(NAMES)
    assert required <= set(NAMES)
    assert object_names() == NAMES
    assert set(SIZE_BOUNDS) == set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_library_mesh_is_a_centred_solid_of_human_scale(name):
    mesh = object_mesh(name)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume > 1e-6  # > 1 cm^3
    low, high = SIZE_BOUNDS[name]
    assert low <= mesh.extents.max() <= high
    np.testing.assert_allclose(_centroid_oracle(mesh), 0.0, atol=1e-9)
    if name in LYING_FLAT:
        assert mesh.extents[2] <= mesh.extents.min() + 1e-9, "a lying object is thinnest along z"
    if name in STANDING:
        assert mesh.extents[2] >= 0.9 * mesh.extents[:2].min(), "a standing object is tall"


def test_object_mesh_returns_a_copy_and_rejects_unknown_names():
    a = object_mesh("mug")
    a.vertices += 1.0
    assert abs(object_mesh("mug").center_mass).max() < 1e-9
    with pytest.raises(KeyError, match="mugg"):
        object_mesh("mugg")
    with pytest.raises(MeshError, match="mugg"):
        load_object("mugg")


def test_library_loads_from_the_shipped_cache_without_coacd(tmp_path, monkeypatch):
    monkeypatch.setenv("DEXPLORE_CACHE", str(tmp_path))  # an empty user cache
    calls = convex.COACD_CALLS
    assets = object_library()
    assert convex.COACD_CALLS == calls, "the shipped hull cache is stale: run build_library_hulls()"
    assert [a.name for a in assets] == NAMES
    assert not any(tmp_path.rglob("*.npz"))
    for asset in assets:
        assert asset.source == LIBRARY_SOURCE
        assert asset.rest_height == pytest.approx(-asset.mesh.vertices[:, 2].min())
        assert asset.rest_height > 0
        row = object_summary(asset)
        assert row["name"] == asset.name and row["hull_count"] == len(asset.hulls)
        np.testing.assert_allclose(row["extents"], asset.mesh.extents)
        assert row["volume"] == pytest.approx(asset.mesh.volume)


def test_shipped_cache_holds_exactly_the_library():
    params = convex.coacd_params(20, 0.05)
    expected = {f"{convex.mesh_hash(object_mesh(n), params)}.npz" for n in NAMES}
    shipped = {p.name for p in convex.SHIPPED_HULLS_DIR.glob("*.npz")}
    assert shipped == expected
    assert sum(p.stat().st_size for p in convex.SHIPPED_HULLS_DIR.glob("*.npz")) < 3_000_000


def _halfspaces(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outward unit normals (F, 3) and offsets (F,) of a convex hull's face planes."""
    tri = vertices[faces].astype(np.float64)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    return normal, np.einsum("ij,ij->i", normal, tri[:, 0])


@pytest.mark.parametrize("name", NAMES)
def test_library_hulls_are_convex_and_cover_the_mesh(name):
    asset = load_object(name)
    mesh = asset.mesh
    assert 1 <= len(asset.hulls) <= 20
    planes = []
    for vertices, faces in asset.hulls:
        assert vertices.dtype == np.float32 and faces.dtype == np.int32
        hull = trimesh.Trimesh(vertices, faces, process=False)
        assert hull.is_watertight and hull.is_convex and hull.volume > 0
        planes.append(_halfspaces(vertices, faces))

    # Every mesh vertex lies in (or within 2 mm of) some hull. CoACD's output is only good
    # to ~10 um (float32 inside), so points within 20 um of the planes of a hull count as
    # in it; the rest get an exact distance from trimesh's closest point.
    violation = np.stack([(mesh.vertices @ n.T - d).max(axis=1) for n, d in planes])
    outside = violation.min(axis=0) > 2e-5
    if outside.any():
        pts = mesh.vertices[outside]
        dist = np.min([trimesh.proximity.closest_point(trimesh.Trimesh(v, f), pts)[1]
                       for v, f in asset.hulls], axis=0)
        assert dist.max() < 0.002

    # The union covers the volume: a uniform sample of the bounding box that falls in some
    # hull estimates the union's volume (> 95 % of the mesh's), and the hulls' summed
    # volume, an upper bound of the union, exceeds the mesh's by at most a 2.5 mm skin on
    # average (shells such as the wine glass bridge across their curved walls).
    rng = np.random.default_rng(0)
    low, high = mesh.bounds
    sample = rng.uniform(low, high, size=(20000, 3))
    in_union = np.zeros(len(sample), bool)
    for n, d in planes:
        in_union |= (sample @ n.T - d).max(axis=1) <= 0
    union_volume = in_union.mean() * np.prod(high - low)
    assert union_volume > 0.95 * mesh.volume
    hull_volume = sum(trimesh.Trimesh(v, f).volume for v, f in asset.hulls)
    assert (hull_volume - mesh.volume) / mesh.area < 0.0025
