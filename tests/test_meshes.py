"""Loading user meshes: every format, units, recentring, and every bad-input error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from dexplore.assets.meshes import MeshError, load_mesh

EXTENTS = np.array([0.04, 0.06, 0.10])
OFFSET = np.array([0.3, -0.2, 0.05])


def _box() -> trimesh.Trimesh:
    """An off-centre 4 x 6 x 10 cm box: volume 2.4e-4 m^3, centroid at OFFSET."""
    return trimesh.creation.box(extents=EXTENTS, transform=trimesh.transformations.translation_matrix(OFFSET))


def _check_box(mesh: trimesh.Trimesh, extents=EXTENTS) -> None:
    assert mesh.is_watertight
    assert mesh.volume == pytest.approx(np.prod(extents), rel=1e-6)
    np.testing.assert_allclose(mesh.extents, extents, atol=1e-7)
    np.testing.assert_allclose(mesh.center_mass, 0.0, atol=1e-9)


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply", ".glb"])
def test_trimesh_formats_load_recentred(tmp_path, suffix):
    path = tmp_path / f"box{suffix}"
    _box().export(path)
    _check_box(load_mesh(path))


def test_scale_converts_millimetres(tmp_path):
    path = tmp_path / "box_mm.stl"
    box = _box()
    box.apply_scale(1000.0)
    box.export(path)
    _check_box(load_mesh(path, scale=0.001))


def test_inside_out_mesh_is_turned_outward(tmp_path):
    box = _box()
    box.invert()
    path = tmp_path / "inverted.obj"
    box.export(path)
    mesh = load_mesh(path)
    assert mesh.volume > 0
    _check_box(mesh)


def _write_usd_box(path: Path, *, meters_per_unit: float, up_axis: str) -> None:
    """A box as six quads, in centimetres, under a translated Xform."""
    from pxr import Gf, Usd, UsdGeom

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if up_axis == "Y" else UsdGeom.Tokens.z)
    xform = UsdGeom.Xform.Define(stage, "/World")
    xform.AddTranslateOp().Set(Gf.Vec3d(5.0, 6.0, 7.0))
    mesh = UsdGeom.Mesh.Define(stage, "/World/Box")
    half = EXTENTS / meters_per_unit / 2.0
    # corner i*4 + j*2 + k sits at (+-x, +-y, +-z) with sign + where the bit is 1
    corners = [Gf.Vec3f(*(float(h if bit else -h) for h, bit in zip(half, (i, j, k))))
               for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    quads = [0, 1, 3, 2, 4, 6, 7, 5, 0, 4, 5, 1, 2, 3, 7, 6, 0, 2, 6, 4, 1, 5, 7, 3]  # outward
    mesh.GetPointsAttr().Set(corners)
    mesh.GetFaceVertexCountsAttr().Set([4] * 6)
    mesh.GetFaceVertexIndicesAttr().Set(quads)
    stage.GetRootLayer().Save()


@pytest.mark.parametrize("up_axis", ["Z", "Y"])
def test_usd_quads_units_and_up_axis(tmp_path, up_axis):
    path = tmp_path / "box.usda"
    _write_usd_box(path, meters_per_unit=0.01, up_axis=up_axis)
    mesh = load_mesh(path)
    # A Y-up stage is rotated so its y becomes z: extents (x, y, z) -> (x, z, y).
    expected = EXTENTS if up_axis == "Z" else EXTENTS[[0, 2, 1]]
    _check_box(mesh, expected)
    assert len(mesh.faces) == 12  # six quads, two triangles each


def _write(path: Path, text: str | bytes) -> Path:
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


def _open_box(tmp_path: Path) -> Path:
    box = _box()
    box.update_faces(np.arange(1, len(box.faces)))  # one triangle missing: a hole
    path = tmp_path / "open.obj"
    box.export(path)
    return path


def _bad_files(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    """Bad input -> (file, a phrase the error must contain)."""
    flat = "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0.05 0.05 0\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
    big, small = _box(), _box()
    big.apply_scale(30.0)
    small.apply_scale(0.01)
    big.export(tmp_path / "big.stl")
    small.export(tmp_path / "small.stl")
    return {
        "unknown suffix": (_write(tmp_path / "box.xyz", "1 2 3\n"), "unknown mesh format"),
        "missing file": (tmp_path / "missing.obj", "no such file"),
        "garbage stl": (_write(tmp_path / "garbage.stl", b"\x00\xffnot a mesh" * 3), ""),
        "garbage glb": (_write(tmp_path / "garbage.glb", b"glTF\x02\x00garbage"), ""),
        "empty obj": (_write(tmp_path / "empty.obj", "# nothing\n"), ""),
        "nan vertex": (_write(tmp_path / "nan.obj", "v nan 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
                              "f 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"), "NaN"),
        "open mesh": (_open_box(tmp_path), "not watertight"),
        "zero volume": (_write(tmp_path / "flat.obj", flat), "zero volume"),
        "too big": (tmp_path / "big.stl", "outside"),
        "too small": (tmp_path / "small.stl", "outside"),
        "bad usd": (_write(tmp_path / "bad.usda", "#usda 1.0\nthis is not usd {{{\n"), ""),
        "usd without mesh": (_write(tmp_path / "nomesh.usda", '#usda 1.0\ndef Xform "World" {}\n'),
                             "no UsdGeom.Mesh"),
    }


@pytest.mark.parametrize("case", [
    "unknown suffix", "missing file", "garbage stl", "garbage glb", "empty obj", "nan vertex",
    "open mesh", "zero volume", "too big", "too small", "bad usd", "usd without mesh",
])
def test_bad_input_raises_mesh_error_naming_the_file(tmp_path, case):
    path, phrase = _bad_files(tmp_path)[case]
    with pytest.raises(MeshError) as info:
        load_mesh(path)
    assert str(path) in str(info.value)
    assert phrase in str(info.value)
    assert isinstance(info.value, ValueError)


def test_repair_fills_a_hole(tmp_path):
    _check_box(load_mesh(_open_box(tmp_path), repair=True))


def test_repair_gives_up_on_an_open_sheet(tmp_path):
    sheet = _write(tmp_path / "sheet.obj", "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0.05 0.05 0.01\n"
                   "f 1 2 3\nf 2 4 3\n")
    with pytest.raises(MeshError, match="even after repair"):
        load_mesh(sheet, repair=True)


def test_bad_scale_argument(tmp_path):
    path = tmp_path / "box.obj"
    _box().export(path)
    with pytest.raises(MeshError, match="scale"):
        load_mesh(path, scale=-1.0)


def test_hull_repair_closes_what_filling_cannot(tmp_path):
    """An open sheet (two triangles, not coplanar): 'fill' gives up, 'hull' takes its convex hull
    (closed, the hull's volume, centroid at the origin)."""
    sheet = _write(tmp_path / "sheet.obj", "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0.05 0.05 0.01\n"
                   "f 1 2 3\nf 2 4 3\n")
    with pytest.raises(MeshError, match="even after repair .*repair='hull'"):
        load_mesh(sheet, repair="fill")
    hull = load_mesh(sheet, repair="hull")
    raw = trimesh.load(sheet, force="mesh")
    assert hull.is_watertight and hull.volume == pytest.approx(raw.convex_hull.volume, rel=1e-9)
    assert np.allclose(hull.center_mass, 0.0, atol=1e-12)
    with pytest.raises(MeshError, match="not watertight.*--object-mesh-repair"):
        load_mesh(sheet)
    with pytest.raises(MeshError, match="repair must be one of"):
        load_mesh(sheet, repair="voxel")
