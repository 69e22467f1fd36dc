"""Per-sequence quality report of a reference, to filter out bad MoCap sequences.

Figures: hand-object penetration (keypoints inside the object mesh), jitter (mean norm of
the third finite difference of the keypoints), acceleration spikes, and contact
plausibility (the object moves while no fingertip is near its surface)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import trimesh

from dexplore.data.reference import Reference
from dexplore.data.rotations import quat_conj, quat_rotate
from dexplore.data.velocities import angular_velocity, linear_velocity

__all__ = ["FINGERTIPS", "QualityThresholds", "QualityReport", "quality_report", "keypoints_in_object_frame"]

FINGERTIPS = (4, 8, 12, 16, 20)
"""Fingertip keypoints (thumb, index, middle, ring, pinky) in the 21-point order."""


@dataclass(frozen=True)
class QualityThresholds:
    """Limits a usable sequence stays within (see :meth:`QualityReport.passes`)."""

    max_penetration: float = 0.01
    """Deepest keypoint inside the object [m]."""
    mean_penetration: float = 0.004
    """Mean over frames of the per-frame deepest penetration [m]."""
    jitter: float = 150.0
    """Mean norm of the keypoints' third derivative [m/s^3]."""
    max_acceleration: float = 60.0
    """Largest keypoint acceleration [m/s^2]."""
    no_contact_motion: float = 0.1
    """Fraction of frames in which the object moves with no fingertip near it."""

    def validate(self) -> None:
        for key, value in asdict(self).items():
            if not value >= 0:
                raise ValueError(f"QualityThresholds.{key} must be >= 0, got {value!r}")


@dataclass(frozen=True)
class QualityReport:
    """Quality figures of one sequence (units in the field docs)."""

    name: str
    frames: int
    max_penetration: float
    """Deepest keypoint inside the object mesh over the sequence [m] (0 = none inside)."""
    mean_penetration: float
    """Mean over frames of the deepest keypoint penetration of that frame [m]."""
    jitter: float
    """Mean over frames and keypoints of |third finite difference| * fps^3 [m/s^3]."""
    max_acceleration: float
    """Largest keypoint acceleration (second finite difference) [m/s^2]."""
    contact_fraction: float
    """Fraction of frames with a fingertip within ``contact_distance`` of the surface."""
    moving_fraction: float
    """Fraction of frames in which the object moves."""
    no_contact_motion: float
    """Fraction of all frames in which the object moves with no fingertip within
    ``contact_distance`` of its surface ("object moves without contact")."""

    def failures(self, thresholds: QualityThresholds | None = None) -> list[str]:
        """Names of the figures above their limit, each as ``"name value > limit"``."""
        th = thresholds or QualityThresholds()
        th.validate()
        out = []
        for key in ("max_penetration", "mean_penetration", "jitter", "max_acceleration", "no_contact_motion"):
            value, limit = getattr(self, key), getattr(th, key)
            if value > limit:
                out.append(f"{key} {value:.4g} > {limit:.4g}")
        return out

    def passes(self, thresholds: QualityThresholds | None = None) -> bool:
        """True when every figure is within ``thresholds`` (defaults: :class:`QualityThresholds`)."""
        return not self.failures(thresholds)

    def as_row(self) -> dict[str, float | int | str]:
        """Plain dict of the figures (for tables and JSON)."""
        return asdict(self)


def keypoints_in_object_frame(ref: Reference) -> np.ndarray:
    """Keypoints expressed in the object frame [m], (T, 21, 3) float64."""
    q = ref.object_quat.astype(np.float64)[:, None, :]
    return quat_rotate(quat_conj(q), ref.keypoints.astype(np.float64) - ref.object_pos[:, None, :])


def quality_report(
    ref: Reference,
    object_mesh: trimesh.Trimesh,
    *,
    contact_distance: float = 0.015,
    moving_speed: float = 0.03,
    moving_angular_speed: float = 0.3,
    smoothing: float = 0.0,
) -> QualityReport:
    """Measure ``ref`` against its object mesh (metres, object frame).

    Args:
        smoothing: Gaussian sigma [s] of :func:`dexplore.data.processing.smooth`, applied to
            ``ref`` before measuring (real MoCap's frame noise fails the jitter limit alone);
            0: measured as given.
        contact_distance: a fingertip closer than this to the surface (or inside) counts as
            contact [m].
        moving_speed, moving_angular_speed: the object "moves" in a frame when its speed
            exceeds either [m/s], [rad/s].
    """
    if smoothing:
        from dexplore.data.processing import smooth

        ref = smooth(ref, smoothing)
    t = ref.num_frames
    local = keypoints_in_object_frame(ref)  # (T, 21, 3)
    radius = float(np.max(np.linalg.norm(object_mesh.vertices, axis=1)))
    # only points within the bounding sphere (+ contact band) need a mesh query
    signed = np.full((t, 21), -np.inf)  # trimesh sign: > 0 inside
    near = np.linalg.norm(local, axis=-1) < radius + contact_distance
    if near.any():
        signed[near] = trimesh.proximity.signed_distance(object_mesh, local[near])
    depth = np.maximum(signed, 0.0)
    per_frame = depth.max(axis=1)
    tips = signed[:, FINGERTIPS]
    contact = np.any(tips > -contact_distance, axis=1)

    speed = np.linalg.norm(linear_velocity(ref.object_pos, ref.fps), axis=-1)
    ang = np.linalg.norm(angular_velocity(ref.object_quat, ref.fps), axis=-1)
    moving = (speed > moving_speed) | (ang > moving_angular_speed)

    kp = ref.keypoints.astype(np.float64)
    if t >= 4:
        jitter = float(np.linalg.norm(np.diff(kp, n=3, axis=0), axis=-1).mean() * ref.fps**3)
    else:
        jitter = 0.0
    if t >= 3:
        max_acc = float(np.linalg.norm(np.diff(kp, n=2, axis=0), axis=-1).max() * ref.fps**2)
    else:
        max_acc = 0.0
    return QualityReport(
        name=ref.name,
        frames=t,
        max_penetration=float(per_frame.max()),
        mean_penetration=float(per_frame.mean()),
        jitter=jitter,
        max_acceleration=max_acc,
        contact_fraction=float(contact.mean()),
        moving_fraction=float(moving.mean()),
        no_contact_motion=float((moving & ~contact).mean()),
    )
