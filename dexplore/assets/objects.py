"""The object library and loading of objects for simulation: the surface mesh, its convex
hulls (CoACD, cached) and its resting height.

Object frame (every object, library or user file): metres, origin at the volume centroid
(centre of mass at uniform density), z up, identity rotation = natural resting pose.

Library objects load from the shipped meshes (:mod:`dexplore.assets.library_meshes`) and
hulls, bit-identical on every install; neither mesh booleans nor CoACD run. After changing a
shape in :mod:`dexplore.assets.object_shapes`, regenerate both with
``python -m dexplore.assets.library_build`` (see :mod:`dexplore.assets.library_build`).

Family objects (:mod:`dexplore.assets.object_families`, e.g. ``mug_r40_h90``) load by name
too: built from their parameters, with the hulls their family gives (no CoACD).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from dexplore.assets.convex import Hull, convex_decompose
from dexplore.assets.library_meshes import library_digests, shipped_mesh
from dexplore.assets.meshes import MeshError, load_mesh
from dexplore.assets.object_families import FAMILY_OBJECTS, family_hulls, family_mesh, family_object_names

LIBRARY_SOURCE = "library"
"""``ObjectAsset.source`` of a bundled procedural object."""
FAMILY_SOURCE = "family"
"""``ObjectAsset.source`` of a parameterised family object."""

MIRRORED_SUFFIX = " (mirrored)"
"""Name suffix of an object reflected for a mirrored reference (:func:`mirrored_object`)."""


def object_names() -> list[str]:
    """Names of the bundled library objects, in a stable order (the shipped manifest's)."""
    return list(library_digests())


def known_object_names() -> list[str]:
    """Every object loadable by name: the library (:func:`object_names`), then the family
    objects (:func:`dexplore.assets.object_families.family_object_names`)."""
    return object_names() + family_object_names()


def object_mesh(name: str) -> trimesh.Trimesh:
    """The watertight mesh of a library object (shipped) or a family object (built), in the
    object frame [m]. Returns a fresh copy each call (callers may modify it).

    Raises:
        KeyError: neither a library nor a family name.
    """
    if name in FAMILY_OBJECTS:
        return family_mesh(name)
    return shipped_mesh(name).copy()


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
    """``"library"``, ``"family"`` or the path of the user's mesh file."""
    file_origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Where the mesh file's own origin lies in the object frame [m] (a user mesh is moved so its
    volume centroid is the origin; poses given about the file's origin need this, see
    :func:`object_frame_pose`). Zero for library and family objects."""


def load_object(
    name_or_path: str | Path,
    *,
    max_hulls: int = 20,
    cache_dir: Path | None = None,
    scale: float = 1.0,
    repair: bool | str = False,
) -> ObjectAsset:
    """A library or family object by name, or a user mesh file (see
    :func:`dexplore.assets.meshes.load_mesh`).

    Args:
        name_or_path: a name from :func:`known_object_names`, or a path to a mesh file.
        max_hulls: at most this many convex hulls (CoACD ``max_convex_hull``); a family
            object keeps its family's hulls (at most 14).
        cache_dir: hull cache folder (default: the user cache; the shipped library cache
            is always read too).
        scale, repair: passed to ``load_mesh`` for user files (ignored for library names);
            ``repair`` "none" | "fill" | "hull" for meshes that are not watertight.

    Raises:
        MeshError: not a library name and not a usable mesh file.
    """
    library = library_digests()
    if isinstance(name_or_path, str) and name_or_path in FAMILY_OBJECTS:
        mesh = family_mesh(name_or_path)
        return ObjectAsset(name=name_or_path, mesh=mesh, hulls=tuple(family_hulls(name_or_path)),
                           rest_height=float(-mesh.bounds[0, 2]), source=FAMILY_SOURCE)
    if isinstance(name_or_path, str) and name_or_path in library:
        name, mesh, source = name_or_path, object_mesh(name_or_path), LIBRARY_SOURCE
    else:
        path = Path(name_or_path)
        if not path.suffix and not path.exists():
            raise MeshError(
                f"{path}: neither a library object ({', '.join(library)}), a family object "
                f"(dexplore.assets.object_families) nor a mesh file"
            )
        mesh = load_mesh(path, scale=scale, repair=repair)
        name, source = path.stem, str(path)
    hulls = convex_decompose(mesh, max_hulls=max_hulls, cache_dir=cache_dir,
                              name=f"library object {name!r}" if source == LIBRARY_SOURCE else source)
    return ObjectAsset(
        name=name,
        mesh=mesh,
        hulls=tuple(hulls),
        rest_height=float(-mesh.bounds[0, 2]),
        source=source,
        file_origin=tuple(mesh.metadata.get("file_origin", (0.0, 0.0, 0.0))) if source != LIBRARY_SOURCE else (0.0, 0.0, 0.0),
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


def mirrored_object(asset: ObjectAsset) -> ObjectAsset:
    """``asset`` reflected across its own x-z plane (y -> -y), as a mirrored reference shows it
    (:func:`dexplore.data.processing.mirror`): mesh and hulls reflected with their triangles
    turned back outward, the same rest height. The hulls are the reflection of the original's
    (a convex piece reflects to a convex piece), so no decomposition runs again."""
    flip = np.array([1.0, -1.0, 1.0])
    mesh = trimesh.Trimesh(np.asarray(asset.mesh.vertices) * flip, np.asarray(asset.mesh.faces)[:, ::-1], process=False)
    hulls = tuple((np.asarray(v * flip.astype(np.float32), np.float32), np.ascontiguousarray(np.asarray(f)[:, ::-1], np.int32))
                  for v, f in asset.hulls)
    return ObjectAsset(name=asset.name + MIRRORED_SUFFIX, mesh=mesh, hulls=hulls, rest_height=asset.rest_height,
                       source=asset.source, file_origin=tuple(float(v) for v in np.asarray(asset.file_origin) * flip))
