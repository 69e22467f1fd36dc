"""A GRAB sequence file in the layouts it is published in -> plain nested dicts and arrays.

Accepted layouts (FACTS.md 5.1):

- GRAB's release, ``grab/sN/<object>_<intent>_<n>.npz``: each top-level key (``rhand``,
  ``lhand``, ``object``, ``table``, ``body``, ``contact``, ``framerate``, ``n_frames``, ...) is
  a 0-d array; the groups are 0-d object arrays holding pickled dicts.
- The same dict saved whole: an ``.npz`` whose only key (``arr_0``, ``data``, ...) holds it, or
  an ``.npy`` 0-d object array.
- Flat archives without pickle: the same fields under keys joined by ``.`` or ``/``
  (``rhand.params.transl``, ``object/params/global_orient``).

Pickle: an archive is first opened with ``allow_pickle=False``; it is reopened with
``allow_pickle=True`` only when it holds object arrays, which GRAB's own layout needs (a pickle
can run code: read only GRAB files you trust). Flat archives never unpickle anything.

Values may be NumPy arrays, lists or torch tensors; 0-d arrays become Python scalars.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

from dexplore.data.loaders.units import fixed_unit_scale
from dexplore.data.reference import ReferenceError

__all__ = ["FRAMERATE_KEYS", "TRANSL_KEYS", "read_grab_file", "field_array", "param_array", "group_params", "translation_unit_scale"]

FRAMERATE_KEYS = ("framerate", "fps", "frame_rate", "mocap_framerate")
"""Top-level keys read as the frame rate [Hz], in this order (GRAB's is ``framerate``)."""

TRANSL_KEYS = ("transl", "trans")
"""Param keys read as a translation (GRAB's is ``transl``)."""
METRE_TRANSLATIONS = 5.0
"""Largest |translation| [file units] read as metres: a GRAB capture spans a few metres."""
MILLIMETRE_TRANSLATIONS = (50.0, 20000.0)
"""Range of the largest |translation| [file units] read as millimetres (a table top is 750 mm high)."""


def _unwrap(v):
    if isinstance(v, np.ndarray) and v.ndim == 0:
        return v.item()
    return v


def _load_archive(path: Path, allow_pickle: bool) -> dict[str, Any]:
    loaded = np.load(path, allow_pickle=allow_pickle)
    if isinstance(loaded, np.ndarray):  # .npy: the whole dict in one 0-d object array
        return {"": _unwrap(loaded)}
    with loaded as data:
        return {k: _unwrap(data[k]) for k in data.files}


def _nest(flat: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Keys joined by '.' or '/' -> nested dicts; a lone key holding the whole dict -> that dict."""
    if len(flat) == 1 and isinstance(next(iter(flat.values())), Mapping):
        return dict(next(iter(flat.values())))
    out: dict[str, Any] = {}
    for key, value in flat.items():
        parts = key.replace("/", ".").split(".")
        node = out
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ReferenceError(f"{where}: GRAB key {key!r} nests under {p!r}, which is a value, not a group")
        if isinstance(node.get(parts[-1]), dict):
            raise ReferenceError(f"{where}: GRAB key {key!r} is both a value and a group")
        node[parts[-1]] = value
    return out


def read_grab_file(path: Path) -> dict[str, Any]:
    """The file's top-level fields as nested dicts (module docstring); raises
    :class:`ReferenceError` naming the file when it is missing or cannot be read."""
    where = str(path)
    if not path.is_file():
        raise ReferenceError(f"{where}: no such file")
    try:
        try:
            flat = _load_archive(path, allow_pickle=False)
        except ValueError as exc:
            if "allow_pickle" not in str(exc):
                raise
            flat = _load_archive(path, allow_pickle=True)  # GRAB's own layout: pickled dicts
    except Exception as exc:  # zip, pickle and decode errors all mean a broken file
        raise ReferenceError(f"{where}: cannot read GRAB file (truncated or corrupt?): {exc}") from None
    data = _nest(flat, where)
    if not isinstance(data, dict) or not data:
        raise ReferenceError(f"{where}: GRAB file holds no fields")
    return data


def field_array(value, what: str, t: int | None, widths: tuple[int, ...], where: str) -> np.ndarray:
    """``value`` as float64 (T, n) with n in ``widths`` and T = ``t`` (None: any T > 0).
    Raises a one-line :class:`ReferenceError` naming ``what``."""
    try:
        a = np.asarray(value.detach().cpu().numpy() if hasattr(value, "detach") else value, np.float64)
    except (TypeError, ValueError) as exc:
        raise ReferenceError(f"{where}: {what} is not numeric ({type(value).__name__}: {exc})") from None
    want = " or ".join(map(str, widths))
    if a.ndim != 2 or a.shape[1] not in widths or len(a) == 0 or (t is not None and len(a) != t):
        frames = t if t is not None else "T"
        raise ReferenceError(f"{where}: {what} has shape {a.shape}, expected ({frames}, {want})")
    if not np.isfinite(a).all():
        raise ReferenceError(f"{where}: {what} holds NaN/Inf")
    return a


def param_array(params: Mapping[str, Any], group: str, names: tuple[str, ...], t: int | None,
                widths: tuple[int, ...], where: str) -> np.ndarray:
    """The first of ``names`` in ``params`` through :func:`field_array`; a one-line
    :class:`ReferenceError` naming the group and field when none is there."""
    for name in names:
        if name in params:
            return field_array(params[name], f"{group}.params.{name}", t, widths, where)
    raise ReferenceError(f"{where}: GRAB group {group!r} lacks params {names[0]!r} ((T, {' or '.join(map(str, widths))}))")


def group_params(data: Mapping[str, Any], name: str, where: str) -> dict[str, Any] | None:
    """The parameter dict of group ``name`` (``data[name]["params"]``, or the group itself when
    its fields sit at its top); None when the file has no such group."""
    group = data.get(name)
    if group is None:
        return None
    if not isinstance(group, Mapping):
        raise ReferenceError(f"{where}: GRAB group {name!r} is a {type(group).__name__}, expected a dict of params")
    params = group.get("params", group)
    if not isinstance(params, Mapping):
        raise ReferenceError(f"{where}: {name}.params is a {type(params).__name__}, expected a dict")
    return dict(params)


def translation_unit_scale(translations: list[np.ndarray], unit: str, where: str) -> float:
    """Factor from the file's translation unit to metres: ``unit`` "m" (1), "mm" (0.001) or
    "auto" (metres when every |translation| is at most 5, millimetres when the largest is
    50 to 20000, else a one-line error)."""
    fixed = fixed_unit_scale(unit, where)
    if fixed is not None:
        return fixed
    reach = max(float(np.abs(a).max()) for a in translations)
    if reach <= METRE_TRANSLATIONS:
        return 1.0
    lo, hi = MILLIMETRE_TRANSLATIONS
    if lo <= reach <= hi:
        return 0.001
    raise ReferenceError(f"{where}: translations reach {reach:.4g} (file units), neither metres (<= {METRE_TRANSLATIONS:g}) "
                         f"nor millimetres ({lo:g} to {hi:g}); pass unit='m' or unit='mm'")
