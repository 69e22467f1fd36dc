"""References from MANO *points* (no MANO parameters, no MANO model file): the 778 MANO mesh
vertices and/or joint positions, as many datasets publish them.

The 21 keypoints (FORMAT.md order) come from, in this order of preference:

- ``joints`` (T, 21, 3) in the 21-keypoint order (``joint_order="openpose"``, MediaPipe /
  manopth output), or (T, 21, 3) as 16 MANO joints then the 5 tips thumb, index, middle, ring,
  pinky (``joint_order="mano"``);
- ``joints`` (T, 16, 3) MANO joints in native order plus ``vertices`` (T, 778, 3): the tips are
  MANO vertices 745, 317, 444 (445 left), 556, 673;
- ``vertices`` alone with a ``joint_regressor`` (16, 778) (joints = regressor @ vertices). The
  joints cannot be had from the vertices without one: MANO's ``J_regressor`` ships only in the
  license-restricted model file, so that case is an error saying what to pass.

Units: ``unit="auto"`` takes metres or millimetres from the hand's size (wrist to middle MCP,
about 0.09 m); anything else is an error naming the source. Joint rotations are not derived:
no consumer in dexplore reads them (the env takes the wrist frame from the keypoints), so the
reference holds identities and ``meta["joint_rotations"] = "absent"`` (FORMAT.md).
"""

from __future__ import annotations

import numpy as np

from dexplore.data.loaders.mano import MANO_TIP_VERTICES, MANO_TO_21
from dexplore.data.loaders.units import fixed_unit_scale
from dexplore.data.processing import CONTROL_FPS, resample
from dexplore.data.reference import Reference, ReferenceError

__all__ = ["keypoints_from_mano_points", "reference_from_mano_points", "HAND_SIZE_M"]

HAND_SIZE_M = (0.03, 0.2)
"""Accepted median wrist-to-middle-MCP distance [m] (MANO's mean hand: 0.095 m)."""


def _points(a, n: int | None, what: str, where: str) -> np.ndarray:
    a = np.asarray(a, np.float64)
    if a.ndim != 3 or a.shape[-1] != 3 or (n is not None and a.shape[1] != n) or len(a) == 0:
        raise ReferenceError(f"{where}: {what} must have shape (T, {n if n is not None else 'K'}, 3), got {a.shape}")
    if not np.isfinite(a).all():
        raise ReferenceError(f"{where}: {what} hold NaN/Inf")
    return a


def keypoints_from_mano_points(*, vertices=None, joints=None, side: str = "right", joint_order: str = "openpose",
                               joint_regressor=None, unit: str = "auto", where: str = "MANO points") -> np.ndarray:
    """The (T, 21, 3) keypoints [m] from MANO vertices and/or joints (module docstring)."""
    if side not in MANO_TIP_VERTICES:
        raise ReferenceError(f"{where}: side must be 'right' or 'left', got {side!r}")
    if joint_order not in ("openpose", "mano"):
        raise ReferenceError(f"{where}: joint_order must be 'openpose' or 'mano', got {joint_order!r}")
    v = _points(vertices, 778, "vertices", where) if vertices is not None else None
    j = _points(joints, None, "joints", where) if joints is not None else None
    if j is None and v is not None and joint_regressor is not None:
        reg = np.asarray(joint_regressor, np.float64)
        if reg.shape != (16, 778):
            raise ReferenceError(f"{where}: joint_regressor must have shape (16, 778), got {reg.shape}")
        j = np.einsum("jv,tvc->tjc", reg, v)
    if j is None:
        raise ReferenceError(
            f"{where}: the 16 MANO joints cannot be had from the vertices alone (MANO's J_regressor is in the "
            "license-restricted model file); pass joints= (the dataset's own, 16 or 21 per frame) or joint_regressor=")
    if v is not None and len(v) != len(j):
        raise ReferenceError(f"{where}: {len(v)} vertex frames but {len(j)} joint frames")
    if j.shape[1] == 21:
        kp = j if joint_order == "openpose" else j[:, list(MANO_TO_21)]
    elif j.shape[1] == 16:
        if v is None:
            raise ReferenceError(f"{where}: 16 MANO joints need the vertices too (the 5 fingertips are MANO vertices)")
        kp = np.concatenate([j, v[:, list(MANO_TIP_VERTICES[side])]], axis=1)[:, list(MANO_TO_21)]
    else:
        raise ReferenceError(f"{where}: joints must hold 16 (MANO) or 21 points per frame, got {j.shape[1]}")
    return kp * _unit_scale(kp, unit, where)


def _unit_scale(kp: np.ndarray, unit: str, where: str) -> float:
    fixed = fixed_unit_scale(unit, where)
    if fixed is not None:
        return fixed
    size = float(np.median(np.linalg.norm(kp[:, 9] - kp[:, 0], axis=-1)))
    lo, hi = HAND_SIZE_M
    for scale in (1.0, 0.001):
        if lo <= size * scale <= hi:
            return scale
    raise ReferenceError(f"{where}: wrist to middle MCP is {size:.4g} (file units): no hand in metres or millimetres "
                         f"([{lo}, {hi}] m); wrong joint order or units?")


OBJECT_NEAR_HAND_M = 2.0
"""Largest median wrist-to-object distance [m] of a recording: a hand that grasps the object is
well within it, and object positions in millimetres beside metre keypoints are far beyond it."""


def _check_object_near_hand(kp: np.ndarray, object_pos, where: str) -> None:
    """ReferenceError when ``object_pos`` (metres) lies implausibly far from the (metre) wrist:
    the usual cause is object positions in millimetres, which unit detection reads for the hand
    points only."""
    pos = np.asarray(object_pos, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[-1] != 3 or len(pos) != len(kp) or not np.isfinite(pos).all():
        return  # Reference names the malformed array
    d = float(np.median(np.linalg.norm(pos - kp[:, 0], axis=-1)))
    if d > OBJECT_NEAR_HAND_M:
        raise ReferenceError(f"{where}: object_pos: the object is {d:.4g} m from the wrist (median over frames); "
                             f"object_pos must be in metres (the hand points' unit is detected, the object's is "
                             f"not): millimetres?")


def reference_from_mano_points(name: str, object_pos, object_quat, object_id: str, fps: float, *,
                               vertices=None, joints=None, side: str = "right", joint_order: str = "openpose",
                               joint_regressor=None, unit: str = "auto", meta: dict | None = None,
                               resample_fps: float | None = CONTROL_FPS, where: str | None = None) -> Reference:
    """A reference from MANO points and object poses (``object_pos`` (T, 3) [m], ``object_quat``
    (T, 4) xyzw, the pose of ``object_id``'s mesh frame), resampled to ``resample_fps`` (None: kept)."""
    where = where or f"reference {name!r}"
    kp = keypoints_from_mano_points(vertices=vertices, joints=joints, side=side, joint_order=joint_order,
                                    joint_regressor=joint_regressor, unit=unit, where=where)
    _check_object_near_hand(kp, object_pos, where)
    rot = np.zeros((len(kp), 16, 4))
    rot[..., 3] = 1.0
    ref = Reference(name=name, keypoints=kp, joint_rotations=rot, object_pos=object_pos, object_quat=object_quat,
                    object_id=object_id, fps=fps, side=side,
                    meta={**(meta or {}), "source_points": "mano_points", "joint_rotations": "absent"})
    return resample(ref, resample_fps) if resample_fps else ref
