"""A small human-hand kinematic model in MANO's conventions, for the synthetic corpus.

The rest pose is the MANO right-hand template (mean shape, flat hand; FACTS.md 4.4), so the
bone lengths are MANO's. Joint frames are aligned with the hand frame at rest (as in MANO),
and a pose is the 16 MANO joint rotations: joint 0 global, the others local to their parent.
In the hand frame of the right hand the fingers point along -x, the palm faces -y and the
thumb lies toward +z.

Each finger is driven by 4 numbers ``(spread, flex1, flex2, flex3)`` [rad]: spread rotates
the first joint about the palm normal, the flexions bend each joint toward the palm. The
thumb's 4 numbers are ``(opposition, flex1, flex2, flex3)``: opposition swings the thumb
about the hand's long axis in front of the palm. :func:`hand_fk` turns rotations into the
21 keypoints, so keypoints and rotations are consistent by construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dexplore.assets.hand_mano import MANO_TEMPLATE_JOINTS

from dexplore.data.rotations import axis_angle_to_quat, quat_mul, quat_rotate

__all__ = [
    "FINGERS",
    "MANO_PARENTS",
    "FINGER_JOINTS",
    "FINGER_KEYPOINTS",
    "KEYPOINT_FROM_JOINT",
    "HandModel",
    "hand_fk",
    "RIGHT_HAND",
]

FINGERS = ("thumb", "index", "middle", "ring", "pinky")
"""Finger order of the finger-parameter arrays (5, 4) and of the tips."""

MANO_PARENTS = (-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14)
"""Parent of each of the 16 MANO joints."""

FINGER_JOINTS = {"thumb": (13, 14, 15), "index": (1, 2, 3), "middle": (4, 5, 6), "ring": (10, 11, 12), "pinky": (7, 8, 9)}
"""MANO joints of each finger, base to distal."""

FINGER_KEYPOINTS = {"thumb": (1, 2, 3, 4), "index": (5, 6, 7, 8), "middle": (9, 10, 11, 12), "ring": (13, 14, 15, 16), "pinky": (17, 18, 19, 20)}
"""21-point keypoints of each finger (3 joints + tip)."""

KEYPOINT_FROM_JOINT = (0, 13, 14, 15, -1, 1, 2, 3, -2, 4, 5, 6, -3, 10, 11, 12, -4, 7, 8, 9, -5)
"""For each of the 21 keypoints, its MANO joint (>= 0) or -(1 + tip index in FINGERS order)."""

_TEMPLATE = MANO_TEMPLATE_JOINTS
"""MANO right-hand template joints [m] (FACTS.md 4.4), shared with the robot-hand palm fit."""

_TIP_LENGTHS = np.array([0.025, 0.022, 0.024, 0.023, 0.020])
"""Distal joint to fingertip [m], thumb..pinky. FACTS.md has no tip lengths (they need the
MANO vertices); these are typical adult distal-phalanx lengths, chosen by us."""


@dataclass(frozen=True, eq=False)
class HandModel:
    """Rest geometry of one hand, in the hand frame (wrist at the origin)."""

    side: str
    """``"right"`` or ``"left"`` (the left one is the right one with x -> -x, as in MANO)."""
    rest_joints: np.ndarray
    """Rest joint positions [m], (16, 3) float64, joint 0 at the origin."""
    rest_tips: np.ndarray
    """Rest fingertip positions [m], (5, 3) float64, FINGERS order."""
    flex_axes: np.ndarray
    """Flexion axis of each finger in the rest frame, (5, 3) unit, FINGERS order."""
    spread_axis: np.ndarray
    """Axis of finger spread and thumb opposition base (palm normal), (3,)."""
    opposition_axis: np.ndarray
    """Axis about which the thumb swings in front of the palm, (3,)."""

    @staticmethod
    def mano(side: str = "right") -> "HandModel":
        joints = _TEMPLATE - _TEMPLATE[0]
        tips = np.zeros((5, 3))
        axes = np.zeros((5, 3))
        palm = np.array([0.0, -1.0, 0.0])
        for k, finger in enumerate(FINGERS):
            j1, j2, j3 = FINGER_JOINTS[finger]
            d = joints[j3] - joints[j2]
            tips[k] = joints[j3] + _TIP_LENGTHS[k] * d / np.linalg.norm(d)
            bone = joints[j2] - joints[j1]
            # rotating a bone d about d x n moves it toward n (the palm side)
            a = np.cross(bone / np.linalg.norm(bone), palm)
            axes[k] = a / np.linalg.norm(a)
        spread = np.array([0.0, 1.0, 0.0])
        # +x rotation swings the thumb (at +z) toward -y, in front of the palm
        opposition = np.array([1.0, 0.0, 0.0])
        if side == "left":
            m = np.array([-1.0, 1.0, 1.0])
            # axes are pseudovectors: under the reflection M they map to -M a
            return HandModel("left", joints * m, tips * m, -axes * m, -spread * m, -opposition * m)
        if side != "right":
            raise ValueError(f"side must be 'right' or 'left', got {side!r}")
        return HandModel("right", joints, tips, axes, spread, opposition)

    def local_rotations(self, params: np.ndarray) -> np.ndarray:
        """Local rotations of joints 1-15 from finger parameters.

        Args:
            params: (..., 5, 4) [rad], FINGERS order; fingers (spread, flex1, flex2, flex3),
                thumb (opposition, flex1, flex2, flex3).
        Returns:
            (..., 16, 4) quaternions xyzw; joint 0 is identity (set the wrist separately).
        """
        params = np.asarray(params, np.float64)
        out = np.zeros(params.shape[:-2] + (16, 4))
        out[..., 3] = 1.0
        for k, finger in enumerate(FINGERS):
            j1, j2, j3 = FINGER_JOINTS[finger]
            p = params[..., k, :]
            base_axis = self.opposition_axis if finger == "thumb" else self.spread_axis
            base = axis_angle_to_quat(p[..., 0:1] * base_axis)
            flex = [axis_angle_to_quat(p[..., i : i + 1] * self.flex_axes[k]) for i in (1, 2, 3)]
            out[..., j1, :] = quat_mul(base, flex[0])
            out[..., j2, :] = flex[1]
            out[..., j3, :] = flex[2]
        return out


RIGHT_HAND = HandModel.mano("right")
"""The right MANO-template hand."""


def hand_fk(model: HandModel, wrist_pos: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """MANO-style forward kinematics to the 21 keypoints.

    Args:
        model: rest geometry.
        wrist_pos: wrist position [m], (..., 3).
        rotations: (..., 16, 4) xyzw; joint 0 = global wrist orientation, joints 1-15 local
            to their parent, all about rest-aligned joint frames.
    Returns:
        keypoints [m], (..., 21, 3) float64, in the 21-point order.
    """
    rotations = np.asarray(rotations, np.float64)
    wrist_pos = np.asarray(wrist_pos, np.float64)
    g = [None] * 16
    pos = [None] * 16
    g[0] = rotations[..., 0, :]
    pos[0] = np.broadcast_to(wrist_pos, rotations.shape[:-2] + (3,))
    rest = model.rest_joints
    for j in range(1, 16):
        p = MANO_PARENTS[j]
        g[j] = quat_mul(g[p], rotations[..., j, :])
        pos[j] = pos[p] + quat_rotate(g[p], rest[j] - rest[p])
    out = []
    for kp in KEYPOINT_FROM_JOINT:
        if kp >= 0:
            out.append(pos[kp])
        else:
            tip = -kp - 1
            j3 = FINGER_JOINTS[FINGERS[tip]][2]
            out.append(pos[j3] + quat_rotate(g[j3], model.rest_tips[tip] - rest[j3]))
    return np.stack(out, axis=-2)
