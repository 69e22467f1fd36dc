"""Loading user object meshes (OBJ / STL / PLY / GLB / GLTF / OFF through trimesh, USD through
usd-core) into the object frame, with the checks that make a mesh usable as a rigid body.

The object frame: metres, origin at the volume centroid (centre of mass at uniform density),
axes as in the file (z up; a Y-up USD stage is rotated to z-up). Every problem raises
:class:`MeshError` naming the file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

TRIMESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")
"""File suffixes read through trimesh."""
USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")
"""File suffixes read through usd-core (``pxr``)."""

MIN_EXTENT = 0.005
"""Smallest allowed largest bounding-box side [m]; below this the scale is surely wrong."""
MAX_EXTENT = 2.0
"""Largest allowed largest bounding-box side [m] for a hand-held object."""


class MeshError(ValueError):
    """A mesh file (or procedural mesh) that cannot be used as a rigid object; the message
    names the file and the problem."""


def load_mesh(path: str | Path, scale: float = 1.0, *, repair: bool | str = False) -> trimesh.Trimesh:
    """Read a triangle mesh and return it in the object frame (metres, origin at the volume
    centroid).

    Args:
        path: mesh file; the suffix picks the reader (:data:`TRIMESH_SUFFIXES`,
            :data:`USD_SUFFIXES`). A file with several parts (GLB scene, USD stage) is merged
            with each part's transform applied.
        scale: factor from file units to metres, applied after any unit the file itself
            declares (USD ``metersPerUnit``). E.g. ``0.001`` for an STL in millimetres.
        repair: what to do when the mesh is not watertight (:data:`REPAIR_MODES`): "none"
            (False, default): an error; "fill" (True): trimesh's repairs (merge duplicate
            vertices, drop degenerate and duplicate faces, fill holes, fix winding), then check
            again; "hull": its convex hull (closed whatever the seams; a concave object's
            hollows fill in, so contacts there are wrong).

    Raises:
        MeshError: unknown suffix, missing or unreadable file, no triangles, NaN/inf
            vertices, not watertight (after repair if asked), inconsistent winding, zero
            volume, or a largest extent outside [5 mm, 2 m] after scaling.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in TRIMESH_SUFFIXES + USD_SUFFIXES:
        raise MeshError(
            f"{path}: unknown mesh format {suffix!r}; use one of "
            f"{', '.join(TRIMESH_SUFFIXES + USD_SUFFIXES)}"
        )
    if not path.is_file():
        raise MeshError(f"{path}: no such file")
    if not (np.isfinite(scale) and scale > 0):
        raise MeshError(f"{path}: scale must be a positive finite number, got {scale}")
    if suffix in USD_SUFFIXES:
        vertices, faces = _read_usd(path)
    else:
        vertices, faces = _read_trimesh(path)
    mesh = trimesh.Trimesh(np.asarray(vertices, np.float64) * scale, faces, process=False)
    return finalize_mesh(mesh, str(path), repair=repair)


REPAIR_MODES = ("none", "fill", "hull")
"""What :func:`load_mesh` does with a mesh that is not watertight: refuse it, fill its holes
(trimesh; small holes only), or take its convex hull (always closed; concave shapes fill in)."""


def _repair_mode(repair, source: str) -> str:
    mode = {False: "none", True: "fill"}.get(repair, repair) if isinstance(repair, bool) else repair
    if mode not in REPAIR_MODES:
        raise MeshError(f"{source}: repair must be one of {REPAIR_MODES} (or a bool), got {repair!r}")
    return mode


def finalize_mesh(mesh: trimesh.Trimesh, source: str, *, repair: bool | str = False) -> trimesh.Trimesh:
    """Check a mesh and move it to the object frame.

    Merges duplicate vertices, checks (and with ``repair`` fixes) watertightness and
    winding, turns inside-out meshes outward, checks volume and scale, then translates the
    volume centroid to the origin; ``mesh.metadata["file_origin"]`` records where the input's
    origin lies in the new frame [m]. ``source`` names the file (or library object) in errors.
    Returns a new mesh; the input is not modified.
    """
    if len(mesh.faces) == 0 or len(mesh.vertices) == 0:
        raise MeshError(f"{source}: the mesh has no triangles")
    if not np.all(np.isfinite(mesh.vertices)):
        raise MeshError(f"{source}: the mesh has NaN or infinite vertex coordinates")
    mesh = mesh.copy()
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    mode = _repair_mode(repair, source)
    if not mesh.is_watertight and mode == "fill":
        trimesh.repair.fill_holes(mesh)
        trimesh.repair.fix_winding(mesh)
        mesh.merge_vertices()
    if not mesh.is_watertight and mode == "hull":
        # scanned / CAD meshes with open seams or several shells: their convex hull is closed
        mesh = mesh.convex_hull
    if not mesh.is_watertight:
        hint = (" even after repair (filling holes); repair='hull' uses its convex hull" if mode == "fill" else
                "; repair='fill' (--object-mesh-repair fill) fills small holes, repair='hull' "
                "(--object-mesh-repair hull) uses the convex hull")
        raise MeshError(f"{source}: the mesh is not watertight (closed){hint}")
    if not mesh.is_winding_consistent:
        if mode != "none":
            trimesh.repair.fix_winding(mesh)
        if not mesh.is_winding_consistent:
            raise MeshError(f"{source}: the mesh's triangle winding is inconsistent")
    with np.errstate(invalid="ignore", divide="ignore"):  # trimesh divides by a zero volume
        volume = mesh.volume
    if not np.isfinite(volume) or abs(volume) < 1e-12:
        raise MeshError(f"{source}: the mesh encloses zero volume")
    if volume < 0:  # closed but inside out
        mesh.invert()
    extent = float(mesh.extents.max())
    if not MIN_EXTENT <= extent <= MAX_EXTENT:
        raise MeshError(
            f"{source}: largest extent {extent:.4g} m is outside [{MIN_EXTENT}, {MAX_EXTENT}] m; "
            "wrong units? pass scale= (e.g. 0.001 for millimetres)"
        )
    centre = np.asarray(mesh.center_mass, np.float64).copy()
    mesh.apply_translation(-centre)
    # where the file's own origin went: a pose given about it needs this to find the object frame
    mesh.metadata["file_origin"] = tuple(float(v) for v in -centre)
    return mesh


def _read_trimesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for corrupt files
        raise MeshError(f"{path}: cannot read the mesh ({type(exc).__name__}: {exc})") from exc
    if not isinstance(loaded, trimesh.Trimesh):
        raise MeshError(f"{path}: the file holds no triangle mesh")
    return np.asarray(loaded.vertices), np.asarray(loaded.faces)


def _read_usd(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """All ``UsdGeom.Mesh`` prims of the stage, in stage metres and z-up, polygons fan-
    triangulated. Returns vertices (V, 3) float64 and faces (F, 3) int64."""
    from pxr import Usd, UsdGeom

    try:
        stage = Usd.Stage.Open(str(path))
    except Exception as exc:
        raise MeshError(f"{path}: cannot open the USD stage ({exc})") from exc
    if stage is None:
        raise MeshError(f"{path}: cannot open the USD stage")
    to_metres = UsdGeom.GetStageMetersPerUnit(stage)
    y_up = UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    all_v, all_f, offset = [], [], 0
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        usd_mesh = UsdGeom.Mesh(prim)
        points = usd_mesh.GetPointsAttr().Get()
        counts = usd_mesh.GetFaceVertexCountsAttr().Get()
        indices = usd_mesh.GetFaceVertexIndicesAttr().Get()
        if points is None or counts is None or indices is None or len(points) == 0:
            continue
        pts = np.asarray(points, np.float64).reshape(-1, 3)
        world = np.asarray(
            UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(Usd.TimeCode.Default()),
            np.float64,
        )  # row-vector convention: p_world = [p, 1] @ M
        pts = pts @ world[:3, :3] + world[3, :3]
        tris = _fan_triangulate(
            np.asarray(counts, np.int64), np.asarray(indices, np.int64), f"{path}: {prim.GetPath()}"
        )
        if tris.size and (tris.max() >= len(pts) or tris.min() < 0):
            raise MeshError(f"{path}: mesh {prim.GetPath()} has face indices out of range")
        if usd_mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded:
            tris = tris[:, ::-1]
        all_v.append(pts)
        all_f.append(tris + offset)
        offset += len(pts)
    if not all_v:
        raise MeshError(f"{path}: the stage holds no UsdGeom.Mesh with points")
    vertices = np.concatenate(all_v) * to_metres
    if y_up:  # Y-up stage -> z-up: rotate +90 deg about x, (x, y, z) -> (x, -z, y)
        vertices = np.stack([vertices[:, 0], -vertices[:, 2], vertices[:, 1]], axis=1)
    return vertices, np.concatenate(all_f)


def _fan_triangulate(counts: np.ndarray, indices: np.ndarray, source: str) -> np.ndarray:
    """Polygons given as per-face vertex counts (P,) and flat vertex indices (sum counts,)
    -> triangles (F, 3) int64, each polygon (v0, v1, ..., vk) as fans (v0, vi, vi+1)."""
    if counts.sum() != len(indices):
        raise MeshError(f"{source}: faceVertexCounts does not add up to len(faceVertexIndices)")
    tris = []
    start = 0
    for n in counts:
        if n >= 3:
            poly = indices[start : start + n]
            fan = np.stack([np.full(n - 2, poly[0]), poly[1:-1], poly[2:]], axis=1)
            tris.append(fan)
        start += n
    return np.concatenate(tris) if tris else np.zeros((0, 3), np.int64)
