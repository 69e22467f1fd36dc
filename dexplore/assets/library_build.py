"""Build tool for the bundled object library: runs the procedural builders of
:mod:`dexplore.assets.object_shapes`, writes the shipped meshes (``assets/objects/meshes/``,
see :mod:`dexplore.assets.library_meshes`) and their CoACD hulls
(``assets/objects/hulls/``), and prints a summary table.

Run after changing a shape::

    pip install -e ".[library]"          # manifold3d for the mesh booleans
    python -m dexplore.assets.library_build           # rewrite what changed, rebuild hulls
    python -m dexplore.assets.library_build --check   # compare only, exit 1 if a shape changed

An object is rewritten only when its regenerated surface differs from the shipped one by
more than :data:`SAME_SURFACE_TOLERANCE` (or it is new). Regenerating under other trimesh /
manifold3d versions gives the same surfaces with a different triangulation, which would
change the hulls and so the task; such objects keep their shipped mesh.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np
import trimesh

from dexplore.assets.convex import SHIPPED_HULLS_DIR, coacd_params, convex_decompose, mesh_hash
from dexplore.assets.library_meshes import (
    LIBRARY_MESHES_DIR,
    MANIFEST_FORMAT,
    MANIFEST_NAME,
    mesh_digest,
    read_library_mesh,
    read_manifest,
)
from dexplore.assets.meshes import MeshError, finalize_mesh
from dexplore.assets.object_shapes import SHAPES

SAME_SURFACE_TOLERANCE = 1e-6
"""Largest vertex-to-surface distance [m], both ways, for two meshes to count as one shape."""

GEOMETRY_PACKAGES = ("trimesh", "manifold3d", "numpy", "scipy")
"""Packages whose versions are recorded with each written mesh."""


def generate_library_mesh(name: str) -> trimesh.Trimesh:
    """Run the procedural builder of a library object and move it to the object frame."""
    return finalize_mesh(SHAPES[name](), f"library object {name!r}")


def surface_distance(a: trimesh.Trimesh, b: trimesh.Trimesh) -> float:
    """Symmetric largest distance [m] from the vertices and face centroids of each mesh to
    the other's surface (a Hausdorff distance sampled at those points)."""
    return max(_largest_distance(a, b), _largest_distance(b, a))


def _largest_distance(a: trimesh.Trimesh, b: trimesh.Trimesh) -> float:
    points = np.concatenate([a.vertices, a.triangles_center])
    # trimesh's answer is the distance to a real surface point, so never too small; some
    # versions (< 5.2) miss the nearest triangle of on-axis vertices, so points it puts
    # beyond the tolerance are measured again against every triangle.
    dist = trimesh.proximity.closest_point(b, points)[1]
    far = dist > SAME_SURFACE_TOLERANCE
    if far.any():
        dist[far] = _point_triangle_distance(points[far], b.triangles)
    return float(dist.max())


def _point_triangle_distance(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Exact distance (P,) from each point (P, 3) to the nearest of triangles (T, 3, 3):
    the nearest point of each triangle by its Voronoi regions (Ericson, Real-Time Collision
    Detection, 5.1.5), minimised over triangles."""
    a, b, c = (triangles[None, :, i] for i in range(3))
    p = points[:, None]
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    bp, cp = p - b, p - c
    d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
    d5, d6 = (ab * cp).sum(-1), (ac * cp).sum(-1)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v, w = vb / denom, vc / denom
        nearest = a + ab * v[..., None] + ac * w[..., None]  # inside the face
        t_ab = np.clip(d1 / (d1 - d3), 0, 1)
        t_ac = np.clip(d2 / (d2 - d6), 0, 1)
        t_bc = np.clip((d4 - d3) / ((d4 - d3) + (d5 - d6)), 0, 1)
    edges = [
        (vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * t_ab[..., None],
        (vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * t_ac[..., None],
        (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), b + (c - b) * t_bc[..., None],
    ]
    for mask, point in zip(edges[::2], edges[1::2]):
        nearest = np.where(mask[..., None], point, nearest)
    corners = [((d1 <= 0) & (d2 <= 0), a), ((d3 >= 0) & (d4 <= d3), b), ((d6 >= 0) & (d5 <= d6), c)]
    for mask, point in corners:
        nearest = np.where(mask[..., None], np.broadcast_to(point, nearest.shape), nearest)
    return np.linalg.norm(nearest - p, axis=-1).min(axis=1)


def compare_to_shipped(name: str, mesh: trimesh.Trimesh, folder: Path, shipped: dict) -> str:
    """``"identical"`` (same bits), ``"same surface"`` (within tolerance), ``"changed"`` or
    ``"new"`` (not in the manifest ``shipped``: name -> entry)."""
    if name not in shipped:
        return "new"
    old = read_library_mesh(folder / f"{name}.npz", shipped[name]["sha256"])
    if mesh_digest(mesh.vertices, mesh.faces) == shipped[name]["sha256"]:
        return "identical"
    return "same surface" if surface_distance(mesh, old) <= SAME_SURFACE_TOLERANCE else "changed"


def _package_versions() -> dict[str, str]:
    out = {}
    for package in GEOMETRY_PACKAGES:
        try:
            out[package] = version(package)
        except PackageNotFoundError:
            out[package] = "absent"
    return out


def _write_atomic(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; shipped files are world-readable
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def build_library(
    check: bool = False,
    folder: Path = LIBRARY_MESHES_DIR,
    hulls_dir: Path = SHIPPED_HULLS_DIR,
) -> dict[str, str]:
    """Regenerate every library object and compare it to the shipped mesh; unless ``check``,
    write new or changed meshes and the manifest, build missing hulls (CoACD, minutes per
    object) and delete hull files no object uses. Prints one row per object to stdout.

    Returns:
        name -> ``"identical"``, ``"same surface"``, ``"changed"`` or ``"new"``.
    """
    folder, hulls_dir = Path(folder), Path(hulls_dir)
    try:
        shipped = {o["name"]: o for o in read_manifest(folder)["objects"]}
    except MeshError:
        if check:
            raise
        shipped = {}
    params = coacd_params(20, 0.05)
    versions = _package_versions()
    statuses, entries, keys = {}, [], set()
    print(f"{'name':12s} {'status':>12s} {'extents [cm]':>20s} {'volume [cm3]':>12s} "
          f"{'hulls':>5s} {'s':>6s}", flush=True)
    for name in SHAPES:
        start = time.perf_counter()
        mesh = generate_library_mesh(name)
        status = statuses[name] = compare_to_shipped(name, mesh, folder, shipped)
        if status in ("identical", "same surface"):
            entry = shipped[name]
            mesh = read_library_mesh(folder / f"{name}.npz", entry["sha256"])
        else:
            entry = {
                "name": name,
                "sha256": mesh_digest(mesh.vertices, mesh.faces),
                "vertex_count": len(mesh.vertices),
                "face_count": len(mesh.faces),
                "built_with": versions,
            }
            if not check:
                arrays = {"vertices": np.asarray(mesh.vertices, np.float64),
                          "faces": np.asarray(mesh.faces, np.int64)}
                _write_atomic(folder / f"{name}.npz", lambda h: np.savez_compressed(h, **arrays))
        entries.append(entry)
        keys.add(f"{mesh_hash(mesh, params)}.npz")
        hull_count = "-"
        if not check:
            hull_count = str(len(convex_decompose(
                mesh, max_hulls=20, cache_dir=hulls_dir, read_shipped=False, name=f"library object {name!r}")))
        ext = " x ".join(f"{100 * e:.1f}" for e in mesh.extents)
        print(f"{name:12s} {status:>12s} {ext:>20s} {1e6 * mesh.volume:12.1f} {hull_count:>5s} "
              f"{time.perf_counter() - start:6.1f}", flush=True)
    if not check:
        manifest = {"format": MANIFEST_FORMAT, "objects": entries}
        text = json.dumps(manifest, indent=1) + "\n"
        _write_atomic(folder / MANIFEST_NAME, lambda h: h.write(text.encode()))
        for stale in set(p.name for p in hulls_dir.glob("*.npz")) - keys:
            (hulls_dir / stale).unlink()
        for name in set(shipped) - set(SHAPES):
            (folder / f"{name}.npz").unlink(missing_ok=True)
    return statuses


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m dexplore.assets.library_build",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true",
                        help="compare only; exit 1 if a shape is new or changed")
    args = parser.parse_args(argv)
    try:
        import manifold3d  # noqa: F401  (the builders' mesh booleans)
    except ImportError:
        print('library_build: needs manifold3d: pip install -e ".[library]"', file=sys.stderr)
        return 2
    try:
        statuses = build_library(check=args.check)
    except MeshError as exc:
        print(f"library_build: error: {exc}", file=sys.stderr)
        return 2
    changed = sorted(n for n, s in statuses.items() if s in ("changed", "new"))
    if args.check and changed:
        print(f"library_build: shapes differ from the shipped meshes: {', '.join(changed)}",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
