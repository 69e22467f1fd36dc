"""The shipped library meshes: bit-identical on every install, loaded without mesh booleans or
CoACD, and still what the procedural builders make."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from dexplore.assets import convex, library_meshes
from dexplore.assets.library_meshes import LIBRARY_MESHES_DIR, read_library_mesh
from dexplore.assets.meshes import MeshError
from dexplore.assets.objects import object_mesh, object_names

MANIFEST = json.loads((LIBRARY_MESHES_DIR / "manifest.json").read_text())

# The hull-cache keys of the fifteen shipped meshes, as committed with the hulls in
# assets/objects/hulls (the geometry every experiment so far trained on).
HULL_KEYS = {
    "mug": "9a77e38fc5afbdabf0912714", "bottle": "c726533fefee35a0df9c9554",
    "cylinder": "077fd30323ed1c6da00c180e", "box": "fb290774fff01e0f1be25580",
    "sphere": "1b27d7fbcc92a1784141f47b", "torus": "5b6d69f1b2749517b2cb21a7",
    "plate": "9d1a679e824c24c073c06e3a", "knife": "2f5b0af453cf0319451bcc25",
    "hammer": "f6befafb817a843969f1ab4a", "banana": "8d6781f9effc4218429bca43",
    "cup": "07fa67ff74a87cf46f508c8b", "wine_glass": "9f6e3223efdeeb5cfb86437c",
    "apple": "2d68d82138afe679a7fe01dc", "flashlight": "05beae2fbab3069de1ccdefe",
    "toothpaste": "6165343cbed495bb3588b771",
}


def _sha256_oracle(vertices: np.ndarray, faces: np.ndarray) -> str:
    """The manifest's digest, spelled out: tag, the four shape numbers as int64, float64
    vertex bytes, int64 face bytes (little endian, C order)."""
    h = hashlib.sha256(b"dexplore-library-mesh-v1")
    h.update(np.array([*vertices.shape, *faces.shape], "<i8").tobytes())
    h.update(np.ascontiguousarray(vertices, "<f8").tobytes())
    h.update(np.ascontiguousarray(faces, "<i8").tobytes())
    return h.hexdigest()


def test_shipped_meshes_match_the_manifest():
    entries = MANIFEST["objects"]
    assert [e["name"] for e in entries] == object_names() == list(HULL_KEYS)
    files = {p.name for p in LIBRARY_MESHES_DIR.iterdir()}
    assert files == {"manifest.json"} | {f"{n}.npz" for n in HULL_KEYS}
    for entry in entries:
        with np.load(LIBRARY_MESHES_DIR / f"{entry['name']}.npz") as data:
            assert set(data.files) == {"vertices", "faces"}
            v, f = data["vertices"], data["faces"]
        assert v.dtype == np.float64 and f.dtype == np.int64
        assert (len(v), len(f)) == (entry["vertex_count"], entry["face_count"])
        assert _sha256_oracle(v, f) == entry["sha256"], entry["name"]
        mesh = object_mesh(entry["name"])
        np.testing.assert_array_equal(mesh.vertices, v)
        np.testing.assert_array_equal(mesh.faces, f)
        assert convex.mesh_hash(mesh, convex.coacd_params(20, 0.05)) == HULL_KEYS[entry["name"]]
    assert sum(p.stat().st_size for p in LIBRARY_MESHES_DIR.iterdir()) < 500_000


def test_a_damaged_library_mesh_fails_naming_the_file(tmp_path):
    entry = MANIFEST["objects"][0]
    with np.load(LIBRARY_MESHES_DIR / f"{entry['name']}.npz") as data:
        v, f = data["vertices"], data["faces"]
    cases = {
        "moved": dict(vertices=v + 1e-12, faces=f),
        "float32": dict(vertices=v.astype(np.float32), faces=f),
        "no_faces": dict(vertices=v),
        "out_of_range": dict(vertices=v, faces=f + len(v)),
    }
    messages = {}
    for label, arrays in cases.items():
        path = tmp_path / f"{label}.npz"
        np.savez(path, **arrays)
        with pytest.raises(MeshError) as info:
            read_library_mesh(path, entry["sha256"])
        messages[label] = str(info.value)
        assert str(path) in messages[label] and "\n" not in messages[label]
    assert "SHA-256" in messages["moved"] and "float64" in messages["float32"]
    assert "out of range" in messages["out_of_range"]
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(MeshError, match="bad.npz: cannot read"):
        read_library_mesh(tmp_path / "bad.npz", None)


_NO_BOOLEANS_NO_COACD = """
import json, sys
sys.modules["manifold3d"] = None   # import manifold3d -> ImportError
sys.modules["coacd"] = None
from dexplore.assets import convex
from dexplore.assets.objects import object_library
assets = object_library()
params = convex.coacd_params(20, 0.05)
print(json.dumps({
    "coacd_calls": convex.COACD_CALLS,
    "keys": {a.name: convex.mesh_hash(a.mesh, params) for a in assets},
    "hulls": {a.name: len(a.hulls) for a in assets},
    "builders_imported": "dexplore.assets.object_shapes" in sys.modules,
}))
"""


def test_library_loads_without_manifold3d_or_coacd(tmp_path):
    env = dict(os.environ, DEXPLORE_CACHE=str(tmp_path))  # an empty user cache
    out = subprocess.run([sys.executable, "-c", _NO_BOOLEANS_NO_COACD], env=env,
                         capture_output=True, text=True, check=True)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["coacd_calls"] == 0
    assert result["keys"] == HULL_KEYS
    assert all(n >= 1 for n in result["hulls"].values()) and len(result["hulls"]) == 15
    assert result["builders_imported"] is False
    assert not any(tmp_path.rglob("*.npz"))


def test_the_builders_still_make_the_shipped_shapes():
    """Under whatever trimesh / manifold3d is installed, each builder's surface is the shipped
    one to 1 um (their triangulation may differ; that is why the meshes are shipped)."""
    pytest.importorskip("manifold3d")
    from dexplore.assets.library_build import (
        SAME_SURFACE_TOLERANCE, generate_library_mesh, surface_distance,
    )

    for name in object_names():
        built, shipped = generate_library_mesh(name), object_mesh(name)
        assert surface_distance(built, shipped) <= SAME_SURFACE_TOLERANCE, name
        assert built.volume == pytest.approx(shipped.volume, rel=1e-6), name


def test_build_tool_writes_a_new_object_and_leaves_the_rest(tmp_path, capsys):
    pytest.importorskip("manifold3d")
    pytest.importorskip("coacd")
    from dexplore.assets.library_build import build_library

    meshes, hulls = tmp_path / "meshes", tmp_path / "hulls"
    shutil.copytree(LIBRARY_MESHES_DIR, meshes)
    shutil.copytree(convex.SHIPPED_HULLS_DIR, hulls)
    manifest = json.loads((meshes / "manifest.json").read_text())
    manifest["objects"] = [e for e in manifest["objects"] if e["name"] != "box"]
    (meshes / "manifest.json").write_text(json.dumps(manifest))
    (meshes / "box.npz").unlink()
    (hulls / f"{HULL_KEYS['box']}.npz").unlink()
    (hulls / "0123456789abcdef01234567.npz").write_bytes(b"stale")
    before = {p.name: p.read_bytes() for p in meshes.glob("*.npz")}
    calls = convex.COACD_CALLS

    statuses = build_library(folder=meshes, hulls_dir=hulls)

    assert statuses["box"] == "new"
    assert set(statuses.values()) <= {"new", "identical", "same surface"}
    assert convex.COACD_CALLS == calls + 1, "only the box is decomposed"
    assert {p.name for p in hulls.glob("*.npz")} == {f"{k}.npz" for k in HULL_KEYS.values()}
    assert all((meshes / n).read_bytes() == b for n, b in before.items())
    rebuilt = json.loads((meshes / "manifest.json").read_text())
    assert [e["name"] for e in rebuilt["objects"]] == list(HULL_KEYS)
    box = read_library_mesh(meshes / "box.npz", rebuilt["objects"][3]["sha256"])
    np.testing.assert_allclose(box.extents, (0.08, 0.06, 0.05))
    assert "box" in capsys.readouterr().out
    library_meshes.read_manifest(meshes)  # valid


def test_surface_distance_is_exact_and_sees_a_moved_surface():
    pytest.importorskip("manifold3d")
    import trimesh

    from dexplore.assets.library_build import _point_triangle_distance, surface_distance

    # Oracle: distance to the surface of the cube [-1, 1]^3, outside and inside.
    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    points = np.random.default_rng(0).uniform(-3.0, 3.0, size=(400, 3))
    outside = np.abs(points).max(axis=1) > 1.0
    expected = np.where(outside, np.linalg.norm(points - np.clip(points, -1, 1), axis=1),
                        1.0 - np.abs(points).max(axis=1))
    np.testing.assert_allclose(_point_triangle_distance(points, box.triangles), expected, atol=1e-12)

    mug = object_mesh("mug")
    moved = mug.copy()
    moved.apply_translation((0.0, 0.0, 2e-5))
    assert surface_distance(mug, mug) < 1e-12  # face centroids: rounding only
    assert surface_distance(mug, moved) == pytest.approx(2e-5, rel=1e-6)
