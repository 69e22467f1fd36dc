"""The human-reference format: one MANO hand + one rigid object, per frame.

A :class:`Reference` is what every loader produces and what the environment consumes. It
is saved as an ``.npz`` archive readable with ``np.load(path, allow_pickle=False)``; the
keys and conventions are described in ``dexplore/data/FORMAT.md``.

Arrays (float32, world frame, metres, quaternions ``(x, y, z, w)``), ``T`` = frame count:

- ``keypoints`` (T, 21, 3): MANO 21 keypoints (0 wrist, 1-4 thumb CMC/MCP/IP/tip, 5-8 index,
  9-12 middle, 13-16 ring, 17-20 pinky).
- ``joint_rotations`` (T, 16, 4): MANO joint rotations in native order (0 wrist, 1-3 index,
  4-6 middle, 7-9 pinky, 10-12 ring, 13-15 thumb); joint 0 is the global wrist orientation,
  the others are local to their parent joint, in MANO's rest-aligned joint frames.
- ``object_pos`` (T, 3), ``object_quat`` (T, 4): pose of the object frame (= the frame of
  the object mesh) in the world.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from dexplore.data.npz_fields import read_npz_fields

__all__ = [
    "FORMAT_VERSION",
    "SUPPORTED_VERSIONS",
    "QUAT_TOLERANCE",
    "ReferenceError",
    "Reference",
    "save_reference",
    "load_reference",
    "check_object_id",
]

FORMAT_VERSION = 1
"""Version written by :func:`save_reference`."""

SUPPORTED_VERSIONS = (1,)
"""Versions :func:`load_reference` reads."""

QUAT_TOLERANCE = 1e-3
"""Largest accepted | 1 - |q| | of a stored quaternion; accepted ones are renormalised."""

SIDES = ("right", "left")
_ARRAY_SHAPES = {"keypoints": (21, 3), "joint_rotations": (16, 4), "object_pos": (3,), "object_quat": (4,)}
"""Each array's shape after its leading frame axis T."""
_ARRAY_KEYS = tuple(_ARRAY_SHAPES)
_SCALAR_KINDS = {"version": "int", "name": "str", "side": "str", "fps": "real", "object_id": "str", "meta": "str"}
"""Each scalar key of a file: an integer, a real number (integer or float) or a string, all 0-d."""
_REQUIRED_KEYS = ("version", "name", "side", "fps", "object_id") + _ARRAY_KEYS
_FILE_KEYS = tuple(_SCALAR_KINDS) + _ARRAY_KEYS
_SCALAR_EXPECTED = {"int": "an integer scalar (shape ())", "real": "a real-number scalar (shape ())",
                    "str": "a string scalar (shape ())"}


class ReferenceError(ValueError):
    """A reference (file or in-memory) breaks the format; the message names the file and
    the problem."""


@dataclass(frozen=True, eq=False)
class Reference:
    """One hand-object MoCap sequence at a fixed frame rate (see module docstring for arrays).

    Construction checks shapes, finiteness, quaternion norms, fps and side, and stores the
    arrays as float32 with renormalised quaternions; it raises :class:`ReferenceError`.
    """

    name: str
    """Sequence name (unique within a corpus)."""
    keypoints: np.ndarray
    """MANO 21 keypoints [m], (T, 21, 3) float32, world frame."""
    joint_rotations: np.ndarray
    """MANO 16 joint rotations, unit quaternions xyzw, (T, 16, 4) float32."""
    object_pos: np.ndarray
    """Object frame origin [m], (T, 3) float32, world frame."""
    object_quat: np.ndarray
    """Object frame orientation, unit quaternions xyzw, (T, 4) float32."""
    object_id: str
    """Object mesh: a library or family object name (``dexplore.assets.objects.known_object_names()``)
    or a mesh file path (relative paths are relative to the reference file's folder)."""
    fps: float
    """Frame rate [Hz], > 0."""
    side: str = "right"
    """Which hand: ``"right"`` or ``"left"``."""
    meta: dict[str, Any] = field(default_factory=dict)
    """Free JSON-serialisable information (source dataset, generator settings, split, ...)."""
    version: int = FORMAT_VERSION
    """Format version."""
    source: str | None = None
    """File it was loaded from (not saved; used to resolve relative object paths)."""

    def __post_init__(self) -> None:
        where = self.source or f"reference {self.name!r}"  # a loaded one is named by its file
        arrays = {key: _numeric_array(getattr(self, key), key, where) for key in _ARRAY_KEYS}
        if not isinstance(self.side, str):
            raise ReferenceError(f"{where}: side must be a string ('right' or 'left'), got {_describe(self.side)}")
        if not _is_number(self.fps):
            raise ReferenceError(f"{where}: fps must be a finite number > 0, got {_describe(self.fps)}")
        _check(arrays, float(self.fps), self.side, where)
        for key in ("joint_rotations", "object_quat"):
            q = arrays[key]
            norm = np.linalg.norm(q.astype(np.float64), axis=-1, keepdims=True)
            # leave float32-unit quaternions bit-identical so save/load round-trips exactly
            arrays[key] = np.where(np.abs(norm - 1.0) > 1e-6, q / norm, q).astype(np.float32)
        for key, value in arrays.items():
            value.setflags(write=False)
            object.__setattr__(self, key, value)
        object.__setattr__(self, "fps", float(self.fps))
        if not isinstance(self.name, str) or not self.name:
            raise ReferenceError(f"{where}: name must be a non-empty string, got {_describe(self.name)}")
        if not isinstance(self.object_id, str) or not self.object_id:
            raise ReferenceError(f"{where}: object_id must be a non-empty string, got {_describe(self.object_id)}")
        if not isinstance(self.meta, dict):
            raise ReferenceError(f"{where}: meta must be a JSON object (a dict), got {_describe(self.meta)}")
        try:
            json.dumps(self.meta)
        except (TypeError, ValueError) as exc:
            raise ReferenceError(f"{where}: meta is not JSON-serialisable ({exc})") from None

    @property
    def num_frames(self) -> int:
        """Frame count T."""
        return int(self.keypoints.shape[0])

    @property
    def duration(self) -> float:
        """Time from the first to the last frame [s] = (T - 1) / fps."""
        return (self.num_frames - 1) / self.fps

    @property
    def times(self) -> np.ndarray:
        """Frame times [s], (T,) float64, starting at 0."""
        return np.arange(self.num_frames) / self.fps

    @property
    def wrist_pos(self) -> np.ndarray:
        """Wrist keypoint [m], (T, 3) float32."""
        return self.keypoints[:, 0]

    def replace(self, **changes: Any) -> "Reference":
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


def _is_number(x: Any) -> bool:
    """A real number (Python or NumPy int / float, 0-d arrays included); not a bool or a
    string that would parse as one."""
    if isinstance(x, np.ndarray):
        return x.shape == () and x.dtype.kind in "iuf"
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_))


def _describe(value: Any) -> str:
    """What a field holds, for an error message: its dtype and shape (arrays), else its type and value."""
    if isinstance(value, np.ndarray):
        if value.shape == ():
            return f"a {value.dtype} scalar {value.item()!r}"[:200]
        return f"a {value.dtype} array of shape {value.shape}"
    return f"{type(value).__name__} {value!r}"[:200]


def _numeric_array(value: Any, key: str, where: str) -> np.ndarray:
    """``value`` as float32, if it is an array of real numbers (any int or float dtype): never
    strings that happen to parse as numbers, bools, complex numbers or objects."""
    tail = ", ".join(map(str, _ARRAY_SHAPES[key]))
    try:
        a = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged nested lists
        raise ReferenceError(f"{where}: {key} must be a float array of shape (T, {tail}), "
                             f"got {type(value).__name__} ({exc})") from None
    if a.dtype.kind not in "iuf":
        raise ReferenceError(f"{where}: {key} must be a float array of shape (T, {tail}), got {_describe(a)}")
    return a.astype(np.float32)


def _check(arrays: dict[str, np.ndarray], fps: float, side: str, where: str) -> None:
    if not np.isfinite(fps) or fps <= 0:
        raise ReferenceError(f"{where}: fps must be a finite number > 0, got {fps!r}")
    if side not in SIDES:
        raise ReferenceError(f"{where}: side must be one of {SIDES}, got {side!r}")
    expected = _ARRAY_SHAPES
    for key, tail in expected.items():
        a = arrays[key]
        if a.ndim != 1 + len(tail) or a.shape[1:] != tail:
            raise ReferenceError(
                f"{where}: {key} must have shape (T, {', '.join(map(str, tail))}), got {a.shape}"
            )
    counts = {key: arrays[key].shape[0] for key in expected}
    if len(set(counts.values())) != 1:
        raise ReferenceError(f"{where}: frame counts differ between arrays: {counts}")
    if counts["keypoints"] == 0:
        raise ReferenceError(f"{where}: empty sequence (0 frames)")
    for key, a in arrays.items():
        if not np.all(np.isfinite(a)):
            bad = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
            raise ReferenceError(f"{where}: {key} holds NaN/Inf (first at index {bad})")
    for key in ("joint_rotations", "object_quat"):
        err = np.abs(1.0 - np.linalg.norm(arrays[key].astype(np.float64), axis=-1))
        if err.max() > QUAT_TOLERANCE:
            bad = np.unravel_index(int(np.argmax(err)), err.shape)
            raise ReferenceError(
                f"{where}: {key} holds a non-unit quaternion at index {tuple(int(i) for i in bad)}"
                f" (| 1 - |q| | = {err.max():.3g} > {QUAT_TOLERANCE})"
            )


def save_reference(ref: Reference, path: str | Path) -> Path:
    """Write ``ref`` to ``path`` (``.npz`` appended if missing), compressed, no pickles.

    Returns the path written."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        path,
        version=np.int64(ref.version),
        name=np.str_(ref.name),
        side=np.str_(ref.side),
        fps=np.float64(ref.fps),
        object_id=np.str_(ref.object_id),
        meta=np.str_(json.dumps(ref.meta, sort_keys=True)),
        **{key: getattr(ref, key) for key in _ARRAY_KEYS},
    )
    return path


def check_object_id(object_id: str, base_dir: Path | None, known_objects: Iterable[str] | None) -> None:
    """Raise :class:`ReferenceError` unless ``object_id`` is a known object name or an
    existing mesh file (absolute, or relative to ``base_dir``).

    ``known_objects=None`` knows every object loadable by name: the bundled library and the
    family objects (``dexplore.assets.objects.known_object_names``)."""
    if known_objects is None:
        from dexplore.assets.object_families import family_object_names
        from dexplore.assets.objects import known_object_names, object_names

        known_objects = known_object_names()
        listed = f"{', '.join(sorted(object_names()))}; or one of the {len(family_object_names())} family objects"
    else:
        known_objects = list(known_objects)
        listed = ", ".join(sorted(known_objects))
    if object_id in set(known_objects):
        return
    p = Path(object_id)
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    if p.is_file():
        return
    raise ReferenceError(
        f"object_id: unknown object {object_id!r}: not a library object ({listed})"
        f" and not an existing mesh file ({p})"
    )


def _read_fields(path: Path) -> dict[str, np.ndarray]:
    """Every key of the archive (:func:`read_npz_fields`): unknown and missing keys and object
    arrays are refused."""

    def object_array(key: str) -> str:
        what = (f"a float array of shape (T, {', '.join(map(str, _ARRAY_SHAPES[key]))})"
                if key in _ARRAY_SHAPES else _SCALAR_EXPECTED[_SCALAR_KINDS[key]])
        return f"{key} must be {what}, got an object array (readable only by unpickling)"

    return read_npz_fields(
        path, required=_REQUIRED_KEYS, allowed=_FILE_KEYS, error=ReferenceError,
        not_archive="not an .npz archive of reference keys (a single {dtype} array)",
        missing_hint=" (is this a dexplore reference?)",
        unknown_hint=f" (a reference holds {', '.join(_FILE_KEYS)})", object_array=object_array)


def _scalar(raw: dict[str, np.ndarray], key: str, where: str):
    """The 0-d field ``key`` as int, float or str, per ``_SCALAR_KINDS``."""
    a, kind = raw[key], _SCALAR_KINDS[key]
    dtype_ok = {"int": "iu", "real": "iuf", "str": "U"}[kind]
    if a.shape != () or a.dtype.kind not in dtype_ok:
        raise ReferenceError(f"{where}: {key} must be {_SCALAR_EXPECTED[kind]}, got {_describe(a)}")
    return {"int": int, "real": float, "str": str}[kind](a.item())


def load_reference(path: str | Path, *, known_objects: Iterable[str] | None = None) -> Reference:
    """Read and validate a reference file written by :func:`save_reference`.

    Args:
        path: the ``.npz`` file.
        known_objects: object names accepted as ``object_id``; ``None`` = the bundled library
            and the family objects. Any other id must be an existing mesh path (relative ones are taken
            relative to the file's folder).
    Raises:
        ReferenceError: one line naming the file, the key and what it should hold: a
            missing/corrupt file, a missing or unknown key, a key of the wrong dtype or shape
            (scalars included; numeric strings, bools and object arrays are refused), an
            unsupported version, NaN/Inf, non-unit quaternions, fps <= 0, an unknown object,
            an empty sequence, mismatched frame counts (``FORMAT.md``, Validation).
    """
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise ReferenceError(f"{where}: no such file")
    raw = _read_fields(path)
    version = _scalar(raw, "version", where)
    if version not in SUPPORTED_VERSIONS:
        raise ReferenceError(
            f"{where}: unsupported format version {version!r} (this code reads {SUPPORTED_VERSIONS})"
        )
    fps = _scalar(raw, "fps", where)
    if not np.isfinite(fps) or not fps > 0:
        raise ReferenceError(f"{where}: fps must be a finite number > 0, got {fps!r}")
    try:
        meta = json.loads(_scalar(raw, "meta", where)) if "meta" in raw else {}
    except json.JSONDecodeError as exc:
        raise ReferenceError(f"{where}: meta is not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise ReferenceError(f"{where}: meta must hold a JSON object ({{...}}), got {type(meta).__name__} {meta!r}"[:300])
    arrays = {k: _numeric_array(raw[k], k, where) for k in _ARRAY_KEYS}
    strings = {k: _scalar(raw, k, where) for k in ("name", "side", "object_id")}
    # the constructor checks the values (shapes, NaN, quaternions, ...), naming the file as its source
    ref = Reference(fps=fps, meta=meta, version=version, source=where, **strings, **arrays)
    try:
        check_object_id(ref.object_id, path.parent, known_objects)
    except ReferenceError as exc:
        raise ReferenceError(f"{where}: {exc}") from None
    return ref
