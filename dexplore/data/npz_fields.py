"""Reading the keys of a format's ``.npz`` archive without unpickling: one reader for the human
and the robot reference formats, each passing its key lists, its error type and its wording; and
finding the files of an earlier set of such archives in a folder."""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

__all__ = ["earlier_npz_set", "read_npz_fields"]


def earlier_npz_set(folder: Path, index: str) -> tuple[list[Path], str]:
    """The files of a set of archives already in ``folder``, and a short listing of them.

    Returns the sorted ``*.npz`` files and the ``index`` file (e.g. ``index.json``), those that
    exist, with a text naming their count and the first three (``"4 files: a.npz, b.npz, c.npz,
    ..."``); ``([], "")`` for a missing folder or one without such files."""
    folder = Path(folder)
    if not folder.is_dir():
        return [], ""
    files = [f for f in sorted(folder.glob("*.npz")) + [folder / index] if f.is_file()]
    if not files:
        return [], ""
    names = ", ".join(f.name for f in files[:3]) + (", ..." if len(files) > 3 else "")
    return files, f"{len(files)} file{'s' if len(files) != 1 else ''}: {names}"


def read_npz_fields(path: Path, *, required: Sequence[str], allowed: Sequence[str], error: type[Exception],
                    not_archive: str, missing_hint: str, unknown_hint: str,
                    object_array: Callable[[str], str]) -> dict[str, np.ndarray]:
    """Every key of the archive at ``path``, each read on its own so that a field the file cannot
    give without unpickling (an object array) is named; missing ``required`` keys and keys not
    in ``allowed`` are refused.

    Every refusal raises ``error`` with one line starting with the path:
    ``not_archive`` (formatted with ``dtype=``) for a bare ``.npy`` array, ``missing keys [...]``
    + ``missing_hint``, ``unknown keys [...]`` + ``unknown_hint``, ``object_array(key)`` for a
    field stored as an object array, and ``cannot read the file ...`` for a truncated or corrupt one.
    """
    where = str(path)
    try:
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):  # a bare .npy array (no context manager), not an archive
            raise error(f"{where}: {not_archive.format(dtype=data.dtype)}")
        with data:
            missing = [k for k in required if k not in data.files]
            if missing:
                raise error(f"{where}: missing keys {missing}{missing_hint}")
            unknown = [k for k in data.files if k not in allowed]
            if unknown:
                raise error(f"{where}: unknown keys {unknown}{unknown_hint}")
            raw = {}
            for key in data.files:
                try:
                    raw[key] = data[key]
                except ValueError as exc:
                    if "allow_pickle" not in str(exc):
                        raise
                    raise error(f"{where}: {object_array(key)}") from None
    except error:
        raise
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        raise error(f"{where}: cannot read the file (truncated or corrupt?): {exc}") from None
    return raw
