"""CoACD decomposition and its content-hash cache (CoACD itself runs on one small mesh)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from dexplore.assets import convex
from dexplore.assets.objects import load_object


def _l_shape() -> trimesh.Trimesh:
    """An L of two 8 x 3 x 3 cm bars: concave, so it needs at least two hulls."""
    a = trimesh.creation.box(extents=(0.08, 0.03, 0.03))
    b = trimesh.creation.box(extents=(0.03, 0.08, 0.03))
    a.apply_translation((0.025, 0.0, 0.0))
    b.apply_translation((0.0, 0.025, 0.0))
    return trimesh.boolean.union([a, b], engine="manifold")


def test_coacd_runs_once_then_the_cache_answers(tmp_path):
    path = tmp_path / "ell.obj"
    _l_shape().export(path)
    cache = tmp_path / "cache"
    calls = convex.COACD_CALLS

    asset = load_object(path, cache_dir=cache)
    assert convex.COACD_CALLS == calls + 1
    assert asset.source == str(path) and asset.name == "ell"
    key = convex.mesh_hash(asset.mesh, convex.coacd_params(20, 0.05))
    assert (cache / f"{key}.npz").is_file()

    # The L's volume is 2 * 8*3*3 - 3*3*3 = 117 cm^3.
    assert asset.mesh.volume == pytest.approx(117e-6, rel=1e-6)
    assert 2 <= len(asset.hulls) <= 20
    hull_volume = 0.0
    for vertices, faces in asset.hulls:
        hull = trimesh.Trimesh(vertices, faces, process=False)
        assert hull.is_watertight and hull.is_convex
        hull_volume += hull.volume
    # Hulls may overlap where the bars meet (at most the 27 cm^3 corner cube twice) but
    # must not bridge the L's notch (one hull of the whole L would add a 5 x 5 / 2 x 3 =
    # 37.5 cm^3 prism).
    assert 0.98 * 117e-6 <= hull_volume <= (117 + 27 + 2) * 1e-6
    _, dist, _ = trimesh.proximity.closest_point(
        trimesh.util.concatenate([trimesh.Trimesh(v, f) for v, f in asset.hulls]), asset.mesh.vertices
    )
    assert dist.max() < 0.002

    again = convex.convex_decompose(asset.mesh, max_hulls=20, cache_dir=cache)
    assert convex.COACD_CALLS == calls + 1, "the second call must come from the cache"
    assert len(again) == len(asset.hulls)
    for (v0, f0), (v1, f1) in zip(asset.hulls, again):
        np.testing.assert_array_equal(v0, v1)
        np.testing.assert_array_equal(f0, f1)


def test_hash_covers_geometry_and_parameters():
    mesh = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    params = convex.coacd_params(20, 0.05)
    key = convex.mesh_hash(mesh, params)
    assert convex.mesh_hash(mesh.copy(), params) == key
    nudged = mesh.copy()
    nudged.vertices[0] += 1e-4
    assert convex.mesh_hash(nudged, params) != key
    assert convex.mesh_hash(mesh, convex.coacd_params(10, 0.05)) != key
    assert convex.mesh_hash(mesh, convex.coacd_params(20, 0.02)) != key


def test_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    hulls = []
    for _ in range(3):
        hull = trimesh.convex.convex_hull(rng.normal(size=(30, 3)))
        hulls.append((hull.vertices.astype(np.float32), hull.faces.astype(np.int32)))
    path = tmp_path / "deep" / "h.npz"
    convex.save_hulls(path, hulls)
    loaded = convex.load_hulls(path)
    assert [p.name for p in path.parent.iterdir()] == ["h.npz"]  # no temporary left behind
    for (v0, f0), (v1, f1) in zip(hulls, loaded):
        assert v1.dtype == np.float32 and f1.dtype == np.int32
        np.testing.assert_array_equal(v0, v1)
        np.testing.assert_array_equal(f0, f1)


def test_user_cache_dir_follows_dexplore_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("DEXPLORE_CACHE", str(tmp_path))
    assert convex.user_cache_dir() == tmp_path / "hulls"
    monkeypatch.delenv("DEXPLORE_CACHE")
    assert convex.user_cache_dir() == convex.Path.home() / ".cache" / "dexplore" / "hulls"


def test_max_hulls_must_be_positive():
    with pytest.raises(ValueError, match="max_hulls"):
        convex.convex_decompose(trimesh.creation.box(), max_hulls=0)
