"""The :class:`Rollout` record (one world's trajectory, everything the viewer and the
exporters draw) and its compact ``.npz`` file format.

A rollout is host data (NumPy, float32): it is filled outside the simulator's hot path by
:class:`dexplore.viewer.recorder.RolloutRecorder` or :class:`dexplore.viewer.live.LiveViewer`,
or built from a MoCap reference by :func:`dexplore.viewer.reference.rollout_from_reference`.

File format (``save_rollout_npz``): a NumPy ``.npz`` archive (compressed), no pickled
objects. Arrays under their field names; names are stored as fixed-width unicode arrays;
scalars as 0-d arrays; the optional :class:`SceneGeometry` under ``geom_*`` keys; the
optional student camera (``points``, ``point_label``, ``camera_pose``, ``camera_fov``) only
when recorded (files without it load with none); ``format_version`` guards against silent
misreads.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dexplore.viewer.errors import RolloutError
from dexplore.viewer.geometry import SceneGeometry

__all__ = ["FORMAT_VERSION", "Rollout", "RolloutError", "load_rollout_npz", "save_rollout_npz"]

FORMAT_VERSION = 1
"""Version of the ``.npz`` layout written by :func:`save_rollout_npz`."""

NUM_MANO_KEYPOINTS = 21


def _f32(a, shape_tail: tuple[int, ...], what: str, where: str) -> np.ndarray:
    a = np.asarray(a, dtype=np.float32)
    if a.ndim != 1 + len(shape_tail) or any(
        want >= 0 and got != want for got, want in zip(a.shape[1:], shape_tail)
    ):
        tail = ", ".join("*" if s < 0 else str(s) for s in shape_tail)
        raise RolloutError(f"{where}: {what} has shape {a.shape}, expected (T, {tail})")
    if not np.all(np.isfinite(a)):
        raise RolloutError(f"{where}: {what} contains NaN or inf")
    return a


@dataclass(frozen=True, eq=False)
class Rollout:
    """One world's trajectory of T frames at ``fps``.

    Body/object poses are world-frame ``(pos xyz [m], quat xyzw)``. ``B`` hand bodies (may
    be 0 for a reference-only replay), ``J`` hand joints, ``R`` reward terms, ``E`` scope
    envelopes (both may be 0).
    """

    sequence_name: str
    """Reference sequence the rollout tracks."""
    hand_name: str
    object_name: str
    fps: float
    """Frames per second [Hz] (the control rate for simulated rollouts)."""
    body_names: tuple[str, ...]
    """Hand body names, length B, in ``body_pose``/``contacts`` column order."""
    body_pose: np.ndarray
    """Robot hand body poses, (T, B, 7) float32 [m, unit quat xyzw]."""
    joint_q: np.ndarray
    """Hand joint positions, (T, J) float32 [rad or m]."""
    object_pose: np.ndarray
    """Simulated object pose, (T, 7) float32."""
    ref_keypoints: np.ndarray
    """Reference MANO keypoints, (T, 21, 3) float32 [m], the 21-point order."""
    ref_object_pose: np.ndarray
    """Reference object pose, (T, 7) float32."""
    contacts: np.ndarray
    """Hand body in contact with the object, (T, B) bool."""
    reward_names: tuple[str, ...] = ()
    reward_terms: np.ndarray | None = None
    """Per-frame reward terms, (T, R) float32; None means R = 0."""
    scope_names: tuple[str, ...] = ()
    scope_envelopes: np.ndarray | None = None
    """RSE scope envelopes kappa_f per frame, (T, E) float32 [units of the criterion, m for
    positions]; None means E = 0."""
    joint_names: tuple[str, ...] = ()
    """Optional names of the J joints (empty: unnamed)."""
    world_index: int = -1
    """World the rollout was recorded from (-1: not from a simulation)."""
    geometry: SceneGeometry | None = None
    """Meshes to draw the hand bodies and the object (optional; the viewer needs it)."""
    points: np.ndarray | None = None
    """The vision student's point cloud per frame, (T, P, 3) float32 [m], world frame; None
    when no camera was recorded."""
    point_label: np.ndarray | None = None
    """Label of each point, (T, P) int8: 0 empty slot, 1 object, 2 hand (``WorldCamera``)."""
    camera_pose: np.ndarray | None = None
    """The student's depth camera, camera -> world, (T, 7) float32 (pos [m], quat xyzw; the
    camera looks along its -Z with +Y up)."""
    camera_fov: tuple[float, float] = (0.0, 0.0)
    """(vertical field of view [rad], width / height) of that camera; (0, 0) without one."""

    @property
    def frame_count(self) -> int:
        return int(self.object_pose.shape[0])

    @property
    def duration(self) -> float:
        """Length [s]."""
        return self.frame_count / self.fps

    def validate(self, where: str = "rollout") -> "Rollout":
        """Check shapes, dtypes and names; returns a copy with arrays coerced to float32/bool
        (and None reward/scope arrays replaced by (T, 0)). Raises :class:`RolloutError`."""
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise RolloutError(f"{where}: fps must be positive, got {self.fps}")
        obj = _f32(self.object_pose, (7,), "object_pose", where)
        T = obj.shape[0]
        if T == 0:
            raise RolloutError(f"{where}: rollout has no frames")
        B = len(self.body_names)
        body = _f32(self.body_pose, (B, 7), "body_pose", where)
        jq = _f32(self.joint_q, (-1,), "joint_q", where)
        kp = _f32(self.ref_keypoints, (NUM_MANO_KEYPOINTS, 3), "ref_keypoints", where)
        rob = _f32(self.ref_object_pose, (7,), "ref_object_pose", where)
        R, E = len(self.reward_names), len(self.scope_names)
        rew = np.zeros((T, 0), np.float32) if self.reward_terms is None else self.reward_terms
        rew = _f32(rew, (R,), "reward_terms", where)
        sco = np.zeros((T, 0), np.float32) if self.scope_envelopes is None else self.scope_envelopes
        sco = _f32(sco, (E,), "scope_envelopes", where)
        for name, a in (("body_pose", body), ("joint_q", jq), ("ref_keypoints", kp),
                        ("ref_object_pose", rob), ("reward_terms", rew), ("scope_envelopes", sco)):
            if a.shape[0] != T:
                raise RolloutError(f"{where}: {name} has {a.shape[0]} frames, object_pose has {T}")
        con = np.asarray(self.contacts)
        if con.shape != (T, B):
            raise RolloutError(f"{where}: contacts has shape {con.shape}, expected ({T}, {B})")
        if self.joint_names and len(self.joint_names) != jq.shape[1]:
            raise RolloutError(
                f"{where}: {len(self.joint_names)} joint_names for {jq.shape[1]} joint_q columns")
        for label, names in (("body_names", self.body_names), ("reward_names", self.reward_names),
                             ("scope_names", self.scope_names)):
            if len(set(names)) != len(names):
                raise RolloutError(f"{where}: duplicate entries in {label}: {list(names)}")
        cam = self._validate_camera(T, where)
        if self.geometry is not None:
            self.geometry.validate(where)
            if len(self.geometry.body_meshes) != B:
                raise RolloutError(
                    f"{where}: geometry has {len(self.geometry.body_meshes)} body meshes for {B} bodies")
        return dataclasses.replace(
            self, fps=float(self.fps), body_names=tuple(self.body_names), body_pose=body,
            joint_q=jq, object_pose=obj, ref_keypoints=kp, ref_object_pose=rob,
            contacts=con.astype(bool), reward_names=tuple(self.reward_names), reward_terms=rew,
            scope_names=tuple(self.scope_names), scope_envelopes=sco,
            joint_names=tuple(self.joint_names), **cam)

    def _validate_camera(self, T: int, where: str) -> dict:
        """The camera fields coerced (all given or none), or RolloutError."""
        given = [k for k in _CAMERA if getattr(self, k) is not None]
        if not given:
            return {}
        if len(given) != len(_CAMERA):
            raise RolloutError(f"{where}: {', '.join(given)} given without "
                               f"{', '.join(k for k in _CAMERA if k not in given)}")
        pts = _f32(self.points, (-1, 3), "points", where)
        pose = _f32(self.camera_pose, (7,), "camera_pose", where)
        lab = np.asarray(self.point_label)
        if pts.shape[0] != T or pose.shape[0] != T or lab.shape != pts.shape[:2]:
            raise RolloutError(f"{where}: points {pts.shape}, point_label {lab.shape} and camera_pose "
                               f"{pose.shape} do not fit {T} frames")
        if lab.size and (lab.min() < 0 or lab.max() > 2):
            raise RolloutError(f"{where}: point_label holds values outside 0 (empty), 1 (object), 2 (hand)")
        fov = tuple(float(x) for x in np.asarray(self.camera_fov, np.float64).reshape(-1))
        if len(fov) != 2 or not (0.0 < fov[0] < np.pi and 0.0 < fov[1] < 100.0):
            raise RolloutError(f"{where}: camera_fov must be (vertical fov in (0, pi) rad, aspect > 0), "
                               f"got {self.camera_fov}")
        return {"points": pts, "point_label": lab.astype(np.int8), "camera_pose": pose, "camera_fov": fov}


_ARRAYS = ("body_pose", "joint_q", "object_pose", "ref_keypoints", "ref_object_pose",
           "contacts", "reward_terms", "scope_envelopes")
_NAMES = ("body_names", "reward_names", "scope_names", "joint_names")
_STRINGS = ("sequence_name", "hand_name", "object_name")
_CAMERA = ("points", "point_label", "camera_pose")


def save_rollout_npz(rollout: Rollout, path: str | Path) -> Path:
    """Write ``rollout`` (validated first) to a compressed ``.npz`` file; returns the path."""
    path = Path(path)
    r = rollout.validate(str(path))
    data: dict[str, np.ndarray] = {"format_version": np.array(FORMAT_VERSION, np.int32)}
    for k in _ARRAYS:
        data[k] = getattr(r, k)
    for k in _NAMES:
        data[k] = np.array(getattr(r, k), dtype=np.str_).reshape(-1)
    for k in _STRINGS:
        data[k] = np.array(getattr(r, k), dtype=np.str_)
    data["fps"] = np.array(r.fps, np.float32)
    data["world_index"] = np.array(r.world_index, np.int32)
    if r.geometry is not None:
        data.update(r.geometry.to_arrays())
    if r.points is not None:
        data.update({k: getattr(r, k) for k in _CAMERA})
        data["camera_fov"] = np.array(r.camera_fov, np.float32)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        np.savez_compressed(f, **data)
    return path


def load_rollout_npz(path: str | Path) -> Rollout:
    """Read a file written by :func:`save_rollout_npz`.

    Raises:
        RolloutError: missing/unreadable file, not an npz, wrong version, missing keys,
            bad shapes or NaNs (the message names the file).
    """
    path = Path(path)
    if not path.is_file():
        raise RolloutError(f"{path}: no such file")
    try:
        npz = np.load(path, allow_pickle=False)
    except Exception as e:  # zipfile.BadZipFile, ValueError, OSError: all mean "not ours"
        raise RolloutError(f"{path}: not a rollout .npz file ({type(e).__name__}: {e})") from None
    with npz:
        keys = set(npz.files)
        required = set(_ARRAYS + _NAMES + _STRINGS + ("fps", "format_version", "world_index"))
        if missing := sorted(required - keys):
            raise RolloutError(f"{path}: not a rollout file, missing arrays {missing}")
        try:
            version = int(npz["format_version"])
            if version != FORMAT_VERSION:
                raise RolloutError(
                    f"{path}: rollout format version {version}, this code reads {FORMAT_VERSION}")
            kw = {k: npz[k] for k in _ARRAYS}
            kw.update({k: tuple(str(s) for s in npz[k]) for k in _NAMES})
            kw.update({k: str(npz[k]) for k in _STRINGS})
            kw["fps"] = float(npz["fps"])
            kw["world_index"] = int(npz["world_index"])
            if "points" in keys:
                if missing := [k for k in _CAMERA + ("camera_fov",) if k not in keys]:
                    raise RolloutError(f"{path}: has points but not {missing}")
                kw.update({k: npz[k] for k in _CAMERA})
                kw["camera_fov"] = tuple(float(x) for x in npz["camera_fov"].reshape(-1))
            geom = SceneGeometry.from_arrays({k: npz[k] for k in keys if k.startswith("geom_")},
                                             str(path))
        except ValueError as e:
            if isinstance(e, RolloutError):
                raise
            raise RolloutError(f"{path}: corrupt rollout file ({e})") from None
    return Rollout(geometry=geom, **kw).validate(str(path))
