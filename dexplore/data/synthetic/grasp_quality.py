"""Force-closure plausibility of a grasp from its fingertip contacts.

A hand that mimics the grasp can only lift the object if the thumb pushes against at least
one finger: their contact normals must point roughly away from each other (object surface
normals at the two tips, angle > ``MIN_OPPOSITION_DEG``). The figures here are computed
from fingertip positions in the object frame (object origin = centre of mass, z up), so
they apply alike to a synthesized :class:`~dexplore.data.synthetic.grasp.Grasp` and to the
keypoints of a stored reference.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import trimesh

from dexplore.data.quality import FINGERTIPS, keypoints_in_object_frame
from dexplore.data.reference import Reference

__all__ = ["MIN_OPPOSITION_DEG", "CONTACT_DISTANCE", "GraspQuality", "grasp_quality", "reference_grasp_quality"]

MIN_OPPOSITION_DEG = 120.0
"""Smallest thumb-finger normal angle of an opposing (force-closure-plausible) grasp [deg]."""
CONTACT_DISTANCE = 0.005
"""A fingertip this close to the surface (or inside) touches it [m]."""
_FINGERS = ("thumb", "index", "middle", "ring", "pinky")


@dataclass(frozen=True)
class GraspQuality:
    """Grasp figures (units in the field docs)."""

    opposition_deg: float
    """Largest angle between the surface normal at the thumb tip and at a touching finger
    tip [deg] (180 = squeezing straight across; 0 when the thumb or every finger is off)."""
    opposing_finger: str
    """The finger giving ``opposition_deg`` ("" when none touches)."""
    contacts: int
    """Fingertips touching the surface (thumb included)."""
    pinch_width: float
    """Distance between the thumb tip and the opposing finger tip [m]."""
    com_offset: float
    """Horizontal distance from the centre of mass to the thumb-finger segment [m] (the
    lever gravity has about the pinch; ~0 when the contacts straddle the centre of mass)."""

    @property
    def opposes(self) -> bool:
        """True when the thumb opposes a finger by more than ``MIN_OPPOSITION_DEG``."""
        return self.opposition_deg > MIN_OPPOSITION_DEG

    def as_meta(self) -> dict:
        """Rounded plain dict for sequence meta / tables."""
        d = asdict(self)
        for k, nd in (("opposition_deg", 2), ("pinch_width", 4), ("com_offset", 4)):
            d[k] = round(float(d[k]), nd)
        return d


def _segment_distance_xy(a: np.ndarray, b: np.ndarray) -> float:
    """Distance from the origin to segment a-b in the xy plane."""
    a, b = a[:2], b[:2]
    d = b - a
    s = np.clip(-np.dot(a, d) / max(float(np.dot(d, d)), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(a + s * d))


def grasp_quality(mesh: trimesh.Trimesh, tips: np.ndarray, contact: np.ndarray | None = None) -> GraspQuality:
    """Figures of the grasp whose fingertips are ``tips``.

    Args:
        mesh: object mesh in its own frame (origin = centre of mass) [m].
        tips: fingertip positions in the object frame, (5, 3) [m], thumb..pinky.
        contact: which tips touch, (5,) bool; default: within ``CONTACT_DISTANCE``.
    """
    tips = np.asarray(tips, np.float64)
    closest, dist, tri = trimesh.proximity.closest_point(mesh, tips)
    if contact is None:
        inside = mesh.contains(tips)
        contact = inside | (dist < CONTACT_DISTANCE)
    contact = np.asarray(contact, bool)
    normals = mesh.face_normals[tri]
    best, finger = 0.0, 0
    if contact[0]:
        for f in range(1, 5):
            if contact[f]:
                ang = float(np.degrees(np.arccos(np.clip(np.dot(normals[0], normals[f]), -1.0, 1.0))))
                if ang > best:
                    best, finger = ang, f
    if finger == 0:
        return GraspQuality(best, "", int(contact.sum()), 0.0, float(np.linalg.norm(tips[0, :2])))
    a, b = closest[0], closest[finger]
    return GraspQuality(best, _FINGERS[finger], int(contact.sum()), float(np.linalg.norm(a - b)), _segment_distance_xy(a, b))


def reference_grasp_quality(ref: Reference, mesh: trimesh.Trimesh, frame: int | None = None) -> GraspQuality:
    """:func:`grasp_quality` of a stored sequence at ``frame`` (default: the middle of the
    ``lift`` phase when ``ref.meta`` has phases, else the frame where the object is highest)."""
    if frame is None:
        phases = ref.meta.get("phases", {}) if isinstance(ref.meta, dict) else {}
        if "lift" in phases:
            frame = (phases["lift"][0] + phases["lift"][1]) // 2
        else:
            frame = int(np.argmax(ref.object_pos[:, 2]))
    local = keypoints_in_object_frame(ref)[frame]
    return grasp_quality(mesh, local[list(FINGERTIPS)])
