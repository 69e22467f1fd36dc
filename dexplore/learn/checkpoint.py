"""Checkpoint files: atomic writes, a `latest` pointer, weights_only loading, RNG states.

A checkpoint is a dict of tensors, containers and primitives only, so torch.load(...,
weights_only=True) reads it back without unpickling arbitrary code."""

from __future__ import annotations

import os
import random
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import IO

import numpy as np
import torch

from dexplore.learn.errors import CheckpointError

LATEST = "latest"
"""Name of the pointer file (next to the checkpoints) holding the newest checkpoint's file name."""


def atomic_write(path: str | Path, write: Callable[[IO[bytes]], None]) -> Path:
    """Write a file so that readers see the old or the new content, never a torn one: write
    a temp file in the same directory, fsync it, os.replace it over path, fsync the dir."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)
    return path


def save_checkpoint(path: str | Path, payload: dict) -> Path:
    """Atomically torch.save payload (tensors / containers / primitives) to path."""
    return atomic_write(path, lambda f: torch.save(payload, f))


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """torch.load(path, weights_only=True); CheckpointError naming the file when it fails."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint file not found")
    if not zipfile.is_zipfile(path):  # else torch's message suggests weights_only=False for a text or cut-off file
        raise CheckpointError(f"{path}: not a checkpoint (torch.save writes a zip archive; this file is not one: "
                              f"cut off, or another kind of file)")
    try:
        return torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:  # torch raises UnpicklingError, RuntimeError, EOFError ...
        # torch's unpickling errors span many lines: one line, as every bad-input message
        raise CheckpointError(f"{path}: cannot load checkpoint ({type(e).__name__}: {' '.join(str(e).split())[:300]})") from e


def write_latest(checkpoint_dir: str | Path, filename: str) -> None:
    """Atomically point checkpoint_dir/latest at filename (a name inside checkpoint_dir)."""
    atomic_write(Path(checkpoint_dir) / LATEST, lambda f: f.write(f"{filename}\n".encode()))


def latest_checkpoint(checkpoint_dir: str | Path) -> Path | None:
    """The checkpoint `latest` points at, or None when there is no pointer yet."""
    pointer = Path(checkpoint_dir) / LATEST
    if not pointer.is_file():
        return None
    target = Path(checkpoint_dir) / pointer.read_text().strip()
    if not target.is_file():
        raise CheckpointError(f"{pointer}: points at {target.name}, which does not exist")
    return target


def capture_rng_state() -> dict:
    """This process's RNG states (torch CPU, every CUDA device if initialized, numpy's
    global, python's random) as tensors / lists / primitives."""
    np_name, np_keys, np_pos, np_has_gauss, np_gauss = np.random.get_state()
    py_version, py_state, py_gauss = random.getstate()
    return {
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() and torch.cuda.is_initialized() else [],
        "numpy": {"name": str(np_name), "keys": torch.from_numpy(np_keys.astype(np.int64)), "pos": int(np_pos),
                  "has_gauss": int(np_has_gauss), "cached_gaussian": float(np_gauss)},
        "python": {"version": int(py_version), "state": list(py_state), "gauss": py_gauss},
    }


def restore_rng_state(state: dict) -> None:
    """Inverse of capture_rng_state."""
    torch.set_rng_state(state["torch"].cpu())
    if state["cuda"]:
        torch.cuda.set_rng_state_all([s.cpu() for s in state["cuda"]])
    n = state["numpy"]
    np.random.set_state((n["name"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"],
                         n["cached_gaussian"]))
    p = state["python"]
    random.setstate((p["version"], tuple(p["state"]), p["gauss"]))
