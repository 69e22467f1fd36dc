"""Convex decomposition of object meshes with CoACD, cached on disk by content hash.

The paper simulates each object as at most 20 convex hulls from CoACD. Decomposition takes
seconds to minutes per mesh, so results are cached as ``<hash>.npz`` where the hash covers
the mesh (vertices rounded to 1 um, faces) and every CoACD parameter. Lookup order: the
given ``cache_dir`` (default: the user cache), then the cache shipped with the package for
the bundled library (``dexplore_assets/objects/hulls``). The user cache is
``$DEXPLORE_CACHE/hulls`` when ``DEXPLORE_CACHE`` is set, else ``~/.cache/dexplore/hulls``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

import dexplore_assets

SHIPPED_HULLS_DIR = dexplore_assets.ROOT / "objects" / "hulls"
"""Hull cache for the bundled object library, committed to the repository."""

COACD_SEED = 0
"""Fixed CoACD random seed, so a decomposition is reproducible."""

COACD_CALLS = 0
"""How many times this process actually ran CoACD (cache misses); read it in tests."""

_log = logging.getLogger(__name__)

Hull = tuple[np.ndarray, np.ndarray]
"""One convex piece: vertices (V, 3) float32 [m] and faces (F, 3) int32, outward winding."""


def user_cache_dir() -> Path:
    """The per-user hull cache: ``$DEXPLORE_CACHE/hulls`` or ``~/.cache/dexplore/hulls``."""
    root = os.environ.get("DEXPLORE_CACHE")
    base = Path(root).expanduser() if root else Path.home() / ".cache" / "dexplore"
    return base / "hulls"


def coacd_params(max_hulls: int, threshold: float) -> dict:
    """The full CoACD argument set used for a decomposition (part of the cache key)."""
    return {
        "threshold": float(threshold),
        "max_convex_hull": int(max_hulls),
        "preprocess_mode": "auto",
        "preprocess_resolution": 50,
        "resolution": 2000,
        "mcts_nodes": 20,
        "mcts_iterations": 150,
        "mcts_max_depth": 3,
        "merge": True,
        "seed": COACD_SEED,
    }


def mesh_hash(mesh: trimesh.Trimesh, params: dict) -> str:
    """SHA-256 (hex, first 24 chars) of the mesh geometry and the CoACD parameters.
    Vertices are rounded to 1 um (and -0.0 folded into 0.0) so that last-bit differences in
    trigonometry between platforms do not change the key of the bundled library."""
    vertices = np.round(np.asarray(mesh.vertices, np.float64), 6) + 0.0
    digest = hashlib.sha256(b"dexplore-coacd-v1")
    digest.update(np.ascontiguousarray(vertices).tobytes())
    digest.update(np.ascontiguousarray(np.asarray(mesh.faces, np.int64)).tobytes())
    digest.update(json.dumps(params, sort_keys=True).encode())
    return digest.hexdigest()[:24]


def convex_decompose(
    mesh: trimesh.Trimesh,
    max_hulls: int = 20,
    threshold: float = 0.05,
    cache_dir: Path | None = None,
    *,
    read_shipped: bool = True,
    name: str | None = None,
) -> list[Hull]:
    """Decompose a watertight mesh into at most ``max_hulls`` convex hulls (CoACD).

    Args:
        mesh: watertight triangle mesh [m]; the hulls come back in the same frame.
        max_hulls: CoACD ``max_convex_hull`` (the paper uses 20), >= 1.
        threshold: CoACD concavity threshold (smaller = more, tighter pieces).
        cache_dir: where to read and write cached results; default :func:`user_cache_dir`.
        read_shipped: also look in the shipped library cache (:data:`SHIPPED_HULLS_DIR`).
        name: what the mesh is (its file), for the progress lines around a CoACD run.

    Returns:
        list of (vertices (V, 3) float32 [m], faces (F, 3) int32): each the convex hull
        (qhull, outward winding) of one CoACD piece; 1 <= len <= max_hulls.
    """
    if max_hulls < 1:
        raise ValueError(f"max_hulls must be >= 1, got {max_hulls}")
    params = coacd_params(max_hulls, threshold)
    key = mesh_hash(mesh, params)
    write_dir = Path(cache_dir) if cache_dir is not None else user_cache_dir()
    for folder in (write_dir, SHIPPED_HULLS_DIR) if read_shipped else (write_dir,):
        cached = folder / f"{key}.npz"
        if cached.is_file():
            return load_hulls(cached)
    what = name or f"a mesh of {len(mesh.faces)} triangles"
    _report(f"CoACD: decomposing {what} into at most {max_hulls} convex hulls; this may take minutes "
            f"(once: the result is cached in {write_dir})...")
    start = time.perf_counter()
    hulls = _run_coacd(mesh, params)
    save_hulls(write_dir / f"{key}.npz", hulls)
    _report(f"CoACD: {what}: {len(hulls)} convex hulls in {time.perf_counter() - start:.0f} s")
    return hulls


def _report(message: str) -> None:
    """A progress line: to the ``dexplore`` loggers when something shows their INFO records
    (:func:`dexplore.sim.progress.show_progress`), else straight to stderr, since a silent
    wait of minutes looks like a hang."""
    if _log.isEnabledFor(logging.INFO) and _log.hasHandlers():
        _log.info(message)
    else:
        print(f"dexplore: {message}", file=sys.stderr, flush=True)


def _run_coacd(mesh: trimesh.Trimesh, params: dict) -> list[Hull]:
    global COACD_CALLS
    import coacd

    coacd.set_log_level("error")
    COACD_CALLS += 1
    parts = coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)),
        **params,
    )
    hulls = []
    for part_vertices, _ in parts:
        # CoACD's pieces are hulls already; re-hulling guarantees closed, outward, convex.
        hull = trimesh.convex.convex_hull(np.asarray(part_vertices, np.float64))
        if hull.volume <= 0:
            continue
        hulls.append((hull.vertices.astype(np.float32), hull.faces.astype(np.int32)))
    if not hulls:
        raise RuntimeError("CoACD returned no convex piece with positive volume")
    return hulls


def save_hulls(path: Path, hulls: list[Hull]) -> None:
    """Write hulls to ``path`` (.npz: ``count``, ``vertices_<i>``, ``faces_<i>``) atomically,
    so concurrent processes never read a half-written file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {"count": np.int32(len(hulls))}
    for i, (v, f) in enumerate(hulls):
        arrays[f"vertices_{i}"] = np.asarray(v, np.float32)
        arrays[f"faces_{i}"] = np.asarray(f, np.int32)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            np.savez_compressed(handle, **arrays)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load_hulls(path: Path) -> list[Hull]:
    """Read hulls written by :func:`save_hulls`."""
    with np.load(path) as data:
        count = int(data["count"])
        return [
            (data[f"vertices_{i}"].astype(np.float32), data[f"faces_{i}"].astype(np.int32))
            for i in range(count)
        ]
