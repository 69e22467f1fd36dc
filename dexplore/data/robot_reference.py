"""The robot-reference format: one robot hand's wrist pose and joint angles + one rigid object, per frame.

A :class:`RobotReference` is what the retargeter (``dexplore-retarget``) and the rollout export
(``dexplore-eval --export-references``) write and what the strict tracker tracks. It is saved as an
``.npz`` archive readable with ``np.load(path, allow_pickle=False)``; keys, units and validation
are described in ``dexplore/data/ROBOT_FORMAT.md``.

Arrays (float32, world frame, metres, radians, quaternions ``(x, y, z, w)``), ``T`` frames,
``J`` finger joints, ``K`` keypoints, ``F`` fingertips:

- ``root_pose`` (T, 7): pose of the hand's root body (the palm frame its spec names).
- ``joint_q`` (T, J): finger joint angles in ``joint_names`` order (actuated and mimic joints);
  every mimic joint equals ``multiplier * q[driver] + offset`` (``mimic``) within ``MIMIC_TOLERANCE``.
- ``keypoints`` (T, K, 3): the hand's tracked keypoints (mapping M, ``keypoint_names``) at
  (root_pose, joint_q), as the producer's forward kinematics placed them.
- ``object_pos`` (T, 3), ``object_quat`` (T, 4): the object's trajectory.
- ``human_fingertips`` (T, F, 3): the human's fingertips the reference was made from (NaN: none);
  evaluation measures E_finger of the strict tracker against them.
- ``fingertip_error`` (T, F) [m]: distance of each robot fingertip to the human's (quality figure;
  NaN where the producer had no human fingertip).
- ``penetration`` (T,) [m]: deepest hand point inside the object per frame (0: none).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from dexplore.data.npz_fields import earlier_npz_set, read_npz_fields

__all__ = ["ROBOT_FORMAT_VERSION", "MIMIC_TOLERANCE", "RobotReferenceError", "RobotReference", "with_mimic",
           "save_robot_reference", "load_robot_reference", "load_robot_references"]

ROBOT_FORMAT_VERSION = 1
KIND = "dexplore-robot-reference"
MIMIC_TOLERANCE = 1e-4
"""Largest accepted |q_mimic - (multiplier * q_driver + offset)| [rad or m]."""
QUAT_TOLERANCE = 1e-3


def with_mimic(joint_q: np.ndarray, joint_names, mimic_joints) -> tuple[np.ndarray, tuple]:
    """``joint_q`` (T, J) [rad or m] in ``joint_names`` order with every mimic joint set to
    ``multiplier * q[driver] + offset`` from its driver's float32 value (so the relation holds in
    float32 too, as the format checks it), and the ``mimic`` tuple of (joint, driver, multiplier,
    offset). ``mimic_joints``: a hand spec's ``mimic_joints`` (objects with those four fields)."""
    q = np.array(joint_q, np.float64)
    names = list(joint_names)
    for m in mimic_joints:
        q[:, names.index(m.joint)] = m.multiplier * q[:, names.index(m.driver)].astype(np.float32) + m.offset
    return q, tuple((m.joint, m.driver, m.multiplier, m.offset) for m in mimic_joints)


_STR_KEYS = ("kind", "name", "hand", "object_id", "source", "meta", "mimic")
_NAME_LISTS = ("joint_names", "keypoint_names", "fingertip_names")
_ARRAYS = ("root_pose", "joint_q", "keypoints", "object_pos", "object_quat", "human_fingertips", "fingertip_error",
           "penetration")
_NAN_OK = ("human_fingertips", "fingertip_error")
_FILE_KEYS = ("version", "fps") + _STR_KEYS + _NAME_LISTS + _ARRAYS


class RobotReferenceError(ValueError):
    """A robot reference breaks the format; the message names the file (or reference) and the field."""


@dataclass(frozen=True, eq=False)
class RobotReference:
    """One robot-hand trajectory (see the module docstring). Construction validates every field and
    raises :class:`RobotReferenceError` naming the field."""

    name: str
    hand: str
    """The hand spec it was made for (a bundled name or a spec file path)."""
    fps: float
    joint_names: tuple[str, ...]
    keypoint_names: tuple[str, ...]
    fingertip_names: tuple[str, ...]
    mimic: tuple[tuple[str, str, float, float], ...]
    """(joint, driver, multiplier, offset) per mimic joint."""
    root_pose: np.ndarray
    joint_q: np.ndarray
    keypoints: np.ndarray
    object_pos: np.ndarray
    object_quat: np.ndarray
    object_id: str
    human_fingertips: np.ndarray
    fingertip_error: np.ndarray
    penetration: np.ndarray
    source: str = ""
    """What it was made from (the human reference's name and file, or the policy checkpoint)."""
    meta: dict[str, Any] = field(default_factory=dict)
    version: int = ROBOT_FORMAT_VERSION
    origin: str | None = None
    """File it was loaded from (not saved; names the file in error messages)."""

    def __post_init__(self) -> None:
        where = self.origin or f"robot reference {self.name!r}"

        def fail(key: str, problem: str) -> None:
            raise RobotReferenceError(f"{where}: {key}: {problem}")

        for key in ("name", "hand", "object_id"):
            v = getattr(self, key)
            if not isinstance(v, str) or not v:
                fail(key, f"must be a non-empty string, got {v!r}"[:200])
        if not isinstance(self.source, str):
            fail("source", "must be a string")
        if isinstance(self.fps, bool) or not isinstance(self.fps, (int, float, np.integer, np.floating)) \
                or not np.isfinite(self.fps) or self.fps <= 0:
            fail("fps", f"must be a finite number > 0, got {self.fps!r}")
        object.__setattr__(self, "fps", float(self.fps))
        for key in _NAME_LISTS:
            names = tuple(getattr(self, key))
            if not names or not all(isinstance(n, str) and n for n in names):
                fail(key, "must be a non-empty list of non-empty names")
            if len(set(names)) != len(names):
                fail(key, f"repeats names {sorted({n for n in names if names.count(n) > 1})}")
            object.__setattr__(self, key, names)
        if not set(self.fingertip_names) <= set(self.keypoint_names):
            fail("fingertip_names", f"{sorted(set(self.fingertip_names) - set(self.keypoint_names))} are not keypoints")
        J, K, F = len(self.joint_names), len(self.keypoint_names), len(self.fingertip_names)
        shapes = {"root_pose": (7,), "joint_q": (J,), "keypoints": (K, 3), "object_pos": (3,), "object_quat": (4,),
                  "human_fingertips": (F, 3), "fingertip_error": (F,), "penetration": ()}
        arrays = {}
        for key, tail in shapes.items():
            a = np.asarray(getattr(self, key))
            if a.dtype.kind not in "iuf":
                fail(key, f"must be a float array of shape (T, {', '.join(map(str, tail))}), got dtype {a.dtype}")
            if a.ndim != 1 + len(tail) or a.shape[1:] != tail:
                fail(key, f"must have shape (T{''.join(', ' + str(t) for t in tail)}), got {a.shape}")
            arrays[key] = a.astype(np.float32)
        counts = {k: a.shape[0] for k, a in arrays.items()}
        if len(set(counts.values())) != 1:
            fail("frames", f"frame counts differ between arrays: {counts}")
        if counts["root_pose"] == 0:
            fail("frames", "empty sequence (0 frames)")
        for key, a in arrays.items():
            bad = ~np.isfinite(a) if key not in _NAN_OK else np.isinf(a)
            if bad.any():
                fail(key, f"holds {'Inf' if key in _NAN_OK else 'NaN/Inf'} (first at index "
                          f"{tuple(int(i) for i in np.argwhere(bad)[0])})")
        if (arrays["penetration"] < 0).any():
            fail("penetration", "must be >= 0 [m]")
        for key, q in (("root_pose", arrays["root_pose"][:, 3:]), ("object_quat", arrays["object_quat"])):
            err = np.abs(1.0 - np.linalg.norm(q.astype(np.float64), axis=-1))
            if err.max() > QUAT_TOLERANCE:
                fail(key, f"holds a non-unit quaternion at frame {int(np.argmax(err))} (| 1 - |q| | = {err.max():.3g})")
        mimic = []
        for m in self.mimic:
            if len(m) != 4 or not isinstance(m[0], str) or not isinstance(m[1], str):
                fail("mimic", f"each entry must be (joint, driver, multiplier, offset), got {m!r}"[:200])
            joint, driver, mult, off = m[0], m[1], float(m[2]), float(m[3])
            for j in (joint, driver):
                if j not in self.joint_names:
                    fail("mimic", f"joint {j!r} is not in joint_names")
            q = arrays["joint_q"]
            dev = np.abs(q[:, self.joint_names.index(joint)] - (mult * q[:, self.joint_names.index(driver)] + off))
            if dev.max() > MIMIC_TOLERANCE:
                fail("joint_q", f"mimic joint {joint!r} departs from {mult} x {driver!r} + {off} by {dev.max():.3g} "
                                f"at frame {int(np.argmax(dev))} (tolerance {MIMIC_TOLERANCE})")
            mimic.append((joint, driver, mult, off))
        object.__setattr__(self, "mimic", tuple(mimic))
        if not isinstance(self.meta, dict):
            fail("meta", "must be a JSON object (a dict)")
        try:
            json.dumps(self.meta)
        except (TypeError, ValueError) as exc:
            fail("meta", f"is not JSON-serialisable ({exc})")
        for key, a in arrays.items():
            a.setflags(write=False)
            object.__setattr__(self, key, a)

    @property
    def num_frames(self) -> int:
        return int(self.root_pose.shape[0])

    def replace(self, **changes: Any) -> "RobotReference":
        return replace(self, **changes)

    def quality(self) -> dict[str, float]:
        """Summary of the quality figures: fingertip error [m] (mean, max over frames and tips, NaN-free
        entries) and penetration [m] (mean, max, share of frames above 1 mm)."""
        e = self.fingertip_error[np.isfinite(self.fingertip_error)]
        p = self.penetration
        return {"fingertip_error_mean_m": float(e.mean()) if e.size else float("nan"),
                "fingertip_error_max_m": float(e.max()) if e.size else float("nan"),
                "penetration_mean_m": float(p.mean()), "penetration_max_m": float(p.max()),
                "penetration_frames_over_1mm": float((p > 1e-3).mean())}


def save_robot_reference(ref: RobotReference, path: str | Path) -> Path:
    """Write ``ref`` to ``path`` (``.npz`` appended if missing), compressed, no pickles; returns the path."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        path, version=np.int64(ref.version), fps=np.float64(ref.fps), kind=np.str_(KIND), name=np.str_(ref.name),
        hand=np.str_(ref.hand), object_id=np.str_(ref.object_id), source=np.str_(ref.source),
        meta=np.str_(json.dumps(ref.meta, sort_keys=True)), mimic=np.str_(json.dumps([list(m) for m in ref.mimic])),
        **{k: np.array(getattr(ref, k), dtype=np.str_) for k in _NAME_LISTS},
        **{k: getattr(ref, k) for k in _ARRAYS},
    )
    return path


def clear_reference_folder(folder: str | Path, *, replace: bool, remedy: str, label: str = "") -> None:
    """Ready ``folder`` for a new set of robot references.

    The strict tracker trains on every ``*.npz`` of a folder, so a second set written into a
    folder that holds an earlier one would mix with it. The earlier set (its ``*.npz`` files
    and ``quality.json``) is refused, a :class:`RobotReferenceError` of one line naming
    ``label + folder``, the files and ``remedy``; with ``replace`` it is deleted instead. A
    missing or empty folder passes; nothing else in the folder is touched."""
    folder = Path(folder)
    old, listing = earlier_npz_set(folder, "quality.json")
    if old and not replace:
        raise RobotReferenceError(f"{label}{folder}: already holds an earlier set of robot references ({listing}): "
                                  f"{remedy}")
    for f in old:
        f.unlink()


def load_robot_reference(path: str | Path) -> RobotReference:
    """Read and validate a file written by :func:`save_robot_reference`.

    Raises :class:`RobotReferenceError`, one line naming the file and the field: a missing or
    corrupt file, a missing or unknown key, a field of the wrong kind or shape, an unsupported
    version, NaN/Inf, non-unit quaternions, mimic joints departing from their drivers."""
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise RobotReferenceError(f"{where}: no such file")
    raw = read_npz_fields(
        path, required=_FILE_KEYS, allowed=_FILE_KEYS, error=RobotReferenceError,
        not_archive="not an .npz archive of robot-reference keys",
        missing_hint=" (is this a dexplore robot reference?)", unknown_hint="",
        object_array=lambda key: f"{key}: an object array (readable only by unpickling)")

    def scalar(key: str, kinds: str):
        a = raw[key]
        if a.shape != () or a.dtype.kind not in kinds:
            raise RobotReferenceError(f"{where}: {key}: must be a {'string' if kinds == 'U' else 'number'} scalar, "
                                      f"got a {a.dtype} array of shape {a.shape}")
        return a.item()

    if scalar("kind", "U") != KIND:
        raise RobotReferenceError(f"{where}: kind: expected {KIND!r}, got {raw['kind'].item()!r}")
    version = scalar("version", "iu")
    if version != ROBOT_FORMAT_VERSION:
        raise RobotReferenceError(f"{where}: version: unsupported {version!r} (this code reads {ROBOT_FORMAT_VERSION})")
    texts = {k: scalar(k, "U") for k in _STR_KEYS}
    parsed = {}
    for key in ("meta", "mimic"):
        try:
            parsed[key] = json.loads(texts[key])
        except json.JSONDecodeError as exc:
            raise RobotReferenceError(f"{where}: {key}: not valid JSON ({exc})") from None
    if not isinstance(parsed["mimic"], list):
        raise RobotReferenceError(f"{where}: mimic: must be a JSON list of [joint, driver, multiplier, offset]")
    names = {}
    for k in _NAME_LISTS:
        a = raw[k]
        if a.ndim != 1 or a.dtype.kind != "U":
            raise RobotReferenceError(f"{where}: {k}: must be a 1-d string array, got a {a.dtype} array of shape {a.shape}")
        names[k] = tuple(str(x) for x in a)
    return RobotReference(
        name=texts["name"], hand=texts["hand"], fps=scalar("fps", "iuf"), object_id=texts["object_id"],
        source=texts["source"], meta=parsed["meta"], mimic=tuple(tuple(m) if isinstance(m, list) else m
                                                                 for m in parsed["mimic"]),
        version=version, origin=where, **names, **{k: raw[k] for k in _ARRAYS})


def load_robot_references(folder: str | Path) -> list[RobotReference]:
    """Every ``*.npz`` robot reference of ``folder`` (sorted by file name); a folder without one is refused."""
    folder = Path(folder)
    if not folder.is_dir():
        raise RobotReferenceError(f"{folder}: not a folder of robot references")
    files = sorted(folder.glob("*.npz"))
    if not files:
        raise RobotReferenceError(f"{folder}: holds no robot-reference .npz file")
    return [load_robot_reference(p) for p in files]
