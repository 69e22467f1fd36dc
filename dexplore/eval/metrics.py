"""The paper's Table 1 metrics, computed from per-frame rollout arrays (NumPy only).

Per frame of a rollout against its reference:

- ``R_err`` [rad]: geodesic angle between the simulated and the reference object rotation.
- ``T_err`` [m]: distance between the simulated and the reference object position
  (reported in cm).
- ``E_finger`` [m]: mean distance between the robot's fingertips and the reference MANO
  fingertips they map to (mapping M; reported in cm).

Success (the paper: "completed without dropping the object or exhibiting large
deviations"): a rollout succeeds when it plays every frame of its reference with every
frame inside :class:`SuccessCriteria`. A rollout stops at its first violating frame, so
its frame averages cover only the frames it played: that is why, as in the paper,
averages over all frames are lower when the success rate is low (failures end early,
mostly in the easy approach phase).

The thresholds are chosen to agree with the paper's figures, where successful rollouts
average T_err ~ 4 cm and R_err ~ 0.5 rad: a frame may deviate by at most 10 cm in
object position (a dropped or flung object exceeds it within a few frames), 1.2 rad in
object rotation, and 12 cm in mean fingertip position.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "LIMIT_NAMES",
    "FrameErrors",
    "SequenceResult",
    "SuccessCriteria",
    "aggregate",
    "first_violation",
    "frame_errors",
    "quat_angle",
    "sequence_result",
]


@dataclass(frozen=True)
class SuccessCriteria:
    """Per-frame limits a successful rollout never exceeds."""

    max_translation_err: float = 0.10
    """Object position error limit [m]."""
    max_rotation_err: float = 1.2
    """Object rotation error limit [rad]."""
    max_finger_err: float = 0.12
    """Mean fingertip error limit [m]."""

    def validate(self) -> None:
        for name in ("max_translation_err", "max_rotation_err", "max_finger_err"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SuccessCriteria.{name} must be > 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class FrameErrors:
    """Per-frame errors of one rollout, each shape (T,)."""

    rotation: np.ndarray
    """Object rotation error [rad]."""
    translation: np.ndarray
    """Object position error [m]."""
    finger: np.ndarray
    """Mean fingertip error [m]."""


@dataclass(frozen=True)
class SequenceResult:
    """Metrics of one rollout."""

    name: str
    success: bool
    frames_played: int
    """Steps judged: up to and including the first violating one, or every step. Step t of a
    rollout from frame 0 is judged against reference frame t + 1, so this is also the index of
    the last judged frame."""
    frames_total: int
    rotation_err: float
    """Mean over played frames [rad]."""
    translation_err: float
    """Mean over played frames [m]."""
    finger_err: float
    """Mean over played frames [m]."""
    ended_by: str = ""
    """Why a failed rollout failed: the limits its first violating frame exceeds, of
    "object_position", "object_rotation", "fingers" (joined by "+" when several), or
    "diverged" / "short" (the physics blew up / fewer frames than the sequence, with no limit
    exceeded); "" for a success."""


LIMIT_NAMES = ("object_position", "object_rotation", "fingers")
"""Names of the three success limits in :attr:`SequenceResult.ended_by`, in that order."""


def quat_angle(q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray:
    """Geodesic angle [rad] between unit quaternions (..., 4), xyzw; sign-invariant."""
    dot = np.abs(np.sum(np.asarray(q_a, np.float64) * np.asarray(q_b, np.float64), axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def frame_errors(
    object_pos: np.ndarray,
    object_rot: np.ndarray,
    ref_object_pos: np.ndarray,
    ref_object_rot: np.ndarray,
    fingertips: np.ndarray,
    ref_fingertips: np.ndarray,
) -> FrameErrors:
    """Errors per frame.

    Args:
        object_pos, ref_object_pos: (T, 3) [m].
        object_rot, ref_object_rot: (T, 4) xyzw.
        fingertips, ref_fingertips: (T, F, 3) [m], robot tips and the reference MANO
            keypoints they map to, in the same order.
    """
    t = len(object_pos)
    for name, a, shape in (
        ("object_rot", object_rot, (t, 4)),
        ("ref_object_pos", ref_object_pos, (t, 3)),
        ("ref_object_rot", ref_object_rot, (t, 4)),
    ):
        if np.shape(a) != shape:
            raise ValueError(f"{name} has shape {np.shape(a)}, expected {shape}")
    if np.shape(fingertips) != np.shape(ref_fingertips) or np.ndim(fingertips) != 3:
        raise ValueError(
            f"fingertips {np.shape(fingertips)} and ref_fingertips {np.shape(ref_fingertips)} must both be (T, F, 3)"
        )
    return FrameErrors(
        rotation=quat_angle(object_rot, ref_object_rot),
        translation=np.linalg.norm(np.asarray(object_pos, np.float64) - ref_object_pos, axis=-1),
        finger=np.linalg.norm(np.asarray(fingertips, np.float64) - ref_fingertips, axis=-1).mean(axis=-1),
    )


def _violations(errors: FrameErrors, criteria: SuccessCriteria) -> np.ndarray:
    """(T, 3) bool: frame t exceeds limit k (order of :data:`LIMIT_NAMES`)."""
    return np.stack([
        errors.translation > criteria.max_translation_err,
        errors.rotation > criteria.max_rotation_err,
        errors.finger > criteria.max_finger_err,
    ], axis=-1)


def _first_row(violations: np.ndarray) -> int | None:
    """Index of the first frame with any violation (``_violations`` rows), or None."""
    idx = np.flatnonzero(violations.any(axis=-1))
    return int(idx[0]) if idx.size else None


def first_violation(errors: FrameErrors, criteria: SuccessCriteria) -> int | None:
    """Index of the first frame outside the criteria, or None when every frame is inside."""
    return _first_row(_violations(errors, criteria))


def sequence_result(
    name: str, errors: FrameErrors, frames_total: int, criteria: SuccessCriteria, diverged: bool = False
) -> SequenceResult:
    """Metrics of one rollout whose per-frame errors cover the frames it played.

    The rollout is cut at its first violating frame (that frame counts as played). It
    succeeds when it played all ``frames_total`` frames with no violation and its
    physics did not diverge.
    """
    n = len(errors.translation)
    if n == 0:
        raise ValueError(f"rollout {name!r} has no frames")
    violations = _violations(errors, criteria)
    bad = _first_row(violations)
    played = n if bad is None else bad + 1
    success = bad is None and n >= frames_total and not diverged
    if bad is not None:
        ended_by = "+".join(name for name, h in zip(LIMIT_NAMES, violations[bad]) if h)
    elif diverged:
        ended_by = "diverged"
    else:
        ended_by = "" if success else "short"
    return SequenceResult(
        name=name,
        success=bool(success),
        frames_played=int(played),
        frames_total=int(frames_total),
        rotation_err=float(errors.rotation[:played].mean()),
        translation_err=float(errors.translation[:played].mean()),
        finger_err=float(errors.finger[:played].mean()),
        ended_by=ended_by,
    )


def aggregate(results: list[SequenceResult], frame_errors_list: list[FrameErrors]) -> dict:
    """Table-1 row: errors averaged over successful rollouts (mean of their per-frame
    errors, all frames of all successful rollouts pooled) and over all played frames of
    all rollouts, and the success rate [%]. Errors in rad / cm."""
    if not results or len(results) != len(frame_errors_list):
        raise ValueError("aggregate needs one FrameErrors per SequenceResult, and at least one")

    def pooled(select):
        parts = {"rotation": [], "translation": [], "finger": []}
        for r, e in zip(results, frame_errors_list):
            if select(r):
                for k in parts:
                    parts[k].append(getattr(e, k)[: r.frames_played])
        if not parts["rotation"]:
            return {k: float("nan") for k in parts}
        return {k: float(np.concatenate(v).mean()) for k, v in parts.items()}

    succ = pooled(lambda r: r.success)
    allf = pooled(lambda r: True)
    return {
        "sequences": len(results),
        "success_rate": 100.0 * float(np.mean([r.success for r in results])),
        "R_err_success": succ["rotation"],
        "R_err_all": allf["rotation"],
        "T_err_success": 100.0 * succ["translation"],
        "T_err_all": 100.0 * allf["translation"],
        "E_finger_success": 100.0 * succ["finger"],
        "E_finger_all": 100.0 * allf["finger"],
    }
