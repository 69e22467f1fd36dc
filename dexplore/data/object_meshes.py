"""Resolve a reference's ``object_id`` to a mesh: a library or family object name, or a mesh
file path."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import trimesh

from dexplore.data.reference import Reference, ReferenceError

__all__ = ["resolve_object_mesh", "reference_object_mesh", "reference_object_path", "library_object_names",
           "known_object_names"]


def library_object_names() -> list[str]:
    """Names of the bundled object library (``dexplore.assets.objects``)."""
    from dexplore.assets.objects import object_names

    return list(object_names())


def known_object_names() -> list[str]:
    """Library names, then family object names (``dexplore.assets.objects.known_object_names``)."""
    from dexplore.assets.objects import known_object_names as names

    return names()


@lru_cache(maxsize=None)
def _named_mesh(name: str) -> trimesh.Trimesh:
    from dexplore.assets.objects import object_mesh

    return object_mesh(name)


@lru_cache(maxsize=64)
def _file_mesh(path: str) -> trimesh.Trimesh:
    mesh = trimesh.load(path, force="mesh", process=True)
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ReferenceError(f"{path}: not a triangle mesh")
    return mesh


def resolve_object_mesh(object_id: str, base_dir: str | Path | None = None) -> trimesh.Trimesh:
    """The mesh (metres, object frame) for ``object_id``.

    A library or family name gives that object's mesh; otherwise ``object_id`` is a mesh file path,
    relative to ``base_dir`` when not absolute. The returned mesh is shared (cached): copy it
    before modifying it."""
    if object_id in known_object_names():
        return _named_mesh(object_id)
    p = Path(object_id)
    if not p.is_absolute() and base_dir is not None:
        p = Path(base_dir) / p
    if not p.is_file():
        raise ReferenceError(f"unknown object {object_id!r}: not a library object and no file {p}")
    return _file_mesh(str(p.resolve()))


def reference_object_mesh(ref: Reference) -> trimesh.Trimesh:
    """The mesh of ``ref.object_id`` (relative paths resolved against ``ref.source``)."""
    base = Path(ref.source).parent if ref.source else None
    return resolve_object_mesh(ref.object_id, base)


def reference_object_path(ref: Reference) -> str:
    """``ref.object_id`` as a consumer loads it, whatever its working directory: a library or
    family name as is, a relative mesh path joined to the reference file's folder (``ref.source``;
    FORMAT.md). The reference itself keeps the path as stored, so it saves back unchanged."""
    if ref.object_id in known_object_names() or Path(ref.object_id).is_absolute() or not ref.source:
        return ref.object_id
    return str(Path(ref.source).parent.resolve() / ref.object_id)
