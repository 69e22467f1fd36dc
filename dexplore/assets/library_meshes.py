"""The shipped meshes of the bundled object library (``assets/objects/meshes/``).

Each library object is stored as ``<name>.npz`` holding ``vertices`` (V, 3) float64 [m],
already in the object frame, and ``faces`` (F, 3) int64. ``manifest.json`` lists the objects
in library order with the SHA-256 of each file's arrays, so that every install loads
bit-identical geometry (and so the same CoACD hulls and the same training task): loading
never runs the procedural builders of :mod:`dexplore.assets.object_shapes`, whose mesh
booleans give differently triangulated meshes under different trimesh / manifold3d
versions. :mod:`dexplore.assets.library_build` regenerates these files.
"""

from __future__ import annotations

import functools
import hashlib
import json
from pathlib import Path

import numpy as np
import trimesh

import dexplore_assets
from dexplore.assets.meshes import MeshError

LIBRARY_MESHES_DIR = dexplore_assets.ROOT / "objects" / "meshes"
"""Folder of the shipped library meshes and their manifest."""

MANIFEST_NAME = "manifest.json"
MANIFEST_FORMAT = 1


def mesh_digest(vertices: np.ndarray, faces: np.ndarray) -> str:
    """SHA-256 (hex) of the exact geometry: vertices as float64 and faces as int64, little
    endian, C order, with their shapes. Any bit of difference changes it."""
    v = np.ascontiguousarray(np.asarray(vertices, "<f8"))
    f = np.ascontiguousarray(np.asarray(faces, "<i8"))
    digest = hashlib.sha256(b"dexplore-library-mesh-v1")
    digest.update(np.asarray(v.shape + f.shape, "<i8").tobytes())
    digest.update(v.tobytes())
    digest.update(f.tobytes())
    return digest.hexdigest()


def read_manifest(folder: Path = LIBRARY_MESHES_DIR) -> dict:
    """The manifest of ``folder``: ``{"format": 1, "built_with": {package: version},
    "objects": [{"name", "sha256", "vertex_count", "face_count"}, ...]}`` in library order.

    Raises:
        MeshError: the file is missing, not JSON, or lacks those fields.
    """
    path = Path(folder) / MANIFEST_NAME
    try:
        manifest = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise MeshError(f"{path}: cannot read the library manifest ({exc})") from exc
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
        raise MeshError(f"{path}: not a format-{MANIFEST_FORMAT} library manifest")
    objects = manifest.get("objects")
    if not isinstance(objects, list) or not all(
        isinstance(o, dict) and isinstance(o.get("name"), str) and isinstance(o.get("sha256"), str)
        for o in objects
    ):
        raise MeshError(f"{path}: 'objects' must be a list of {{name, sha256, ...}} entries")
    return manifest


@functools.lru_cache(maxsize=None)
def library_digests() -> dict[str, str]:
    """Library name -> SHA-256 of its shipped mesh, in library order."""
    return {o["name"]: o["sha256"] for o in read_manifest()["objects"]}


def read_library_mesh(path: Path, expected_sha256: str | None) -> trimesh.Trimesh:
    """One shipped mesh file as a ``Trimesh`` built with ``process=False``, so the arrays are
    exactly those stored.

    Raises:
        MeshError: unreadable file, missing or malformed arrays, face indices out of range,
            or (when ``expected_sha256`` is given) a digest that differs from it.
    """
    try:
        with np.load(path, allow_pickle=False) as data:
            vertices, faces = data["vertices"], data["faces"]
    except (OSError, ValueError, KeyError) as exc:
        raise MeshError(f"{path}: cannot read the library mesh ({exc})") from exc
    if vertices.dtype != np.float64 or vertices.ndim != 2 or vertices.shape[1] != 3:
        raise MeshError(f"{path}: 'vertices' must be (V, 3) float64, got {vertices.shape} {vertices.dtype}")
    if faces.dtype != np.int64 or faces.ndim != 2 or faces.shape[1] != 3:
        raise MeshError(f"{path}: 'faces' must be (F, 3) int64, got {faces.shape} {faces.dtype}")
    if faces.size == 0 or faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshError(f"{path}: face indices out of range (or no faces)")
    if expected_sha256 is not None and mesh_digest(vertices, faces) != expected_sha256:
        raise MeshError(f"{path}: the mesh does not match the SHA-256 in {MANIFEST_NAME}")
    return trimesh.Trimesh(vertices, faces, process=False)


@functools.lru_cache(maxsize=None)
def shipped_mesh(name: str) -> trimesh.Trimesh:
    """The shipped mesh of a library object (cached; callers copy before modifying).

    Raises:
        KeyError: ``name`` is not in the manifest.
        MeshError: the file is missing, malformed, or differs from the manifest.
    """
    digests = library_digests()
    if name not in digests:
        raise KeyError(f"unknown library object {name!r}; known: {', '.join(digests)}")
    return read_library_mesh(LIBRARY_MESHES_DIR / f"{name}.npz", digests[name])
