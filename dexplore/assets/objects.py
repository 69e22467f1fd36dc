"""The object library and loading of objects for simulation: the surface mesh, its convex
hulls (CoACD, cached) and its resting height.

Object frame (every object, library or user file): metres, origin at the volume centroid
(centre of mass at uniform density), z up, identity rotation = natural resting pose.

After changing a shape, regenerate the shipped hull cache (delete the old
``assets/objects/hulls/*.npz`` first) and print the summary table with
``python -c "from dexplore.assets.objects import build_library_hulls; build_library_hulls()"``
(``python -m dexplore.assets.objects`` does the same, with a harmless runpy warning).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import trimesh

from dexplore.assets.convex import SHIPPED_HULLS_DIR, Hull, convex_decompose
from dexplore.assets.meshes import MeshError, finalize_mesh, load_mesh
from dexplore.assets.object_shapes import SHAPES

LIBRARY_SOURCE = "library"
"""``ObjectAsset.source`` of a bundled procedural object."""


def object_names() -> list[str]:
    """Names of the bundled procedural objects, in a stable order."""
    return list(SHAPES)


def object_mesh(name: str) -> trimesh.Trimesh:
    """The procedural watertight mesh of a library object, in the object frame [m].
    Returns a fresh copy each call (callers may modify it)."""
    return _library_mesh(name).copy()


@functools.lru_cache(maxsize=None)
def _library_mesh(name: str) -> trimesh.Trimesh:
    if name not in SHAPES:
        raise KeyError(f"unknown library object {name!r}; known: {', '.join(SHAPES)}")
    return finalize_mesh(SHAPES[name](), f"library object {name!r}")


@dataclass(frozen=True, eq=False)
class ObjectAsset:
    """An object ready for the simulator, the corpus generator and the viewer."""

    name: str
    """Library name, or the file's stem for a user mesh."""
    mesh: trimesh.Trimesh
    """The watertight surface in the object frame [m] (nearest-surface queries, rendering)."""
    hulls: tuple[Hull, ...]
    """Convex pieces for collision: (vertices (V, 3) float32 [m], faces (F, 3) int32),
    object frame, 1 to max_hulls of them."""
    rest_height: float
    """z [m] of the object origin when it rests upright on the table (= -min z of the mesh)."""
    source: str
    """``"library"`` or the path of the user's mesh file."""


def load_object(
    name_or_path: str | Path,
    *,
    max_hulls: int = 20,
    cache_dir: Path | None = None,
    scale: float = 1.0,
    repair: bool = False,
) -> ObjectAsset:
    """A library object by name, or a user mesh file (see :func:`dexplore.assets.meshes.load_mesh`).

    Args:
        name_or_path: a name from :func:`object_names`, or a path to a mesh file.
        max_hulls: at most this many convex hulls (CoACD ``max_convex_hull``).
        cache_dir: hull cache folder (default: the user cache; the shipped library cache
            is always read too).
        scale, repair: passed to ``load_mesh`` for user files (ignored for library names).

    Raises:
        MeshError: not a library name and not a usable mesh file.
    """
    if isinstance(name_or_path, str) and name_or_path in SHAPES:
        name, mesh, source = name_or_path, object_mesh(name_or_path), LIBRARY_SOURCE
    else:
        path = Path(name_or_path)
        if not path.suffix and not path.exists():
            raise MeshError(
                f"{path}: neither a library object ({', '.join(SHAPES)}) nor a mesh file"
            )
        mesh = load_mesh(path, scale=scale, repair=repair)
        name, source = path.stem, str(path)
    hulls = convex_decompose(mesh, max_hulls=max_hulls, cache_dir=cache_dir)
    return ObjectAsset(
        name=name,
        mesh=mesh,
        hulls=tuple(hulls),
        rest_height=float(-mesh.bounds[0, 2]),
        source=source,
    )


def object_library(max_hulls: int = 20) -> list[ObjectAsset]:
    """Every library object, in :func:`object_names` order."""
    return [load_object(name, max_hulls=max_hulls) for name in object_names()]


def object_summary(asset: ObjectAsset) -> dict:
    """One row of a summary table: name, source, extents [m] (3 floats, x y z), volume [m^3],
    hull count, total hull vertex count, rest height [m]."""
    return {
        "name": asset.name,
        "source": asset.source,
        "extents": tuple(float(e) for e in asset.mesh.extents),
        "volume": float(asset.mesh.volume),
        "hull_count": len(asset.hulls),
        "hull_vertex_count": int(sum(len(v) for v, _ in asset.hulls)),
        "rest_height": asset.rest_height,
    }


def build_library_hulls() -> None:
    """Build the shipped hull cache for the whole library and print the summary table."""
    import time

    print(f"{'name':12s} {'extents [cm]':>20s} {'volume [cm3]':>12s} {'hulls':>5s} {'verts':>6s} {'s':>6s}")
    for name in object_names():
        start = time.perf_counter()
        mesh = object_mesh(name)
        hulls = convex_decompose(mesh, max_hulls=20, cache_dir=SHIPPED_HULLS_DIR)
        asset = ObjectAsset(name, mesh, tuple(hulls), float(-mesh.bounds[0, 2]), LIBRARY_SOURCE)
        row = object_summary(asset)
        ext = " x ".join(f"{100 * e:.1f}" for e in row["extents"])
        print(
            f"{name:12s} {ext:>20s} {1e6 * row['volume']:12.1f} {row['hull_count']:5d} "
            f"{row['hull_vertex_count']:6d} {time.perf_counter() - start:6.1f}",
            flush=True,
        )


if __name__ == "__main__":
    build_library_hulls()
