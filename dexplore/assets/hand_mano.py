"""The MANO wrist frame, the MANO template hand, and the palm-alignment fit.

MANO wrist frame (one definition shared by the synthetic corpus, the reference
loaders and the env), built from 21-keypoint positions (order in README):

- origin: keypoint 0 (wrist);
- x: unit vector wrist -> keypoint 9 (middle1), i.e. along the middle metacarpal;
- y: the part of keypoint 5 - keypoint 13 (ring1 -> index1, across the palm)
  orthogonal to x, normalised;
- z = x cross y (right-handed). For a right hand, +z points out of the back of the
  hand (dorsal) and the palm faces -z; for a left hand the same rule gives a palmar +z.

``mano_wrist_to_root`` in a hand spec is the pose of the robot root (palm body) frame
expressed in this frame: ``X_world_root = X_world_manowrist * X_manowrist_root``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

# MANO right hand, mean shape, zero pose: 16 joints in native order [m]
# (FACTS.md section 4.4).
MANO_TEMPLATE_JOINTS = np.array(
    [
        [0.09566994, 0.00638343, 0.0061863],
        [0.00757268, 0.00118307, 0.0268723],
        [-0.02510622, 0.00519243, 0.02908936],
        [-0.04726213, 0.003894, 0.02897524],
        [0.00100949, 0.00490447, 0.00282876],
        [-0.03017318, 0.00676579, -0.00276574],
        [-0.05307782, 0.00551369, -0.00671026],
        [0.02688296, -0.0035569, -0.03702303],
        [0.00986855, -0.00349507, -0.04952181],
        [-0.00599835, -0.00418623, -0.05985371],
        [0.01393437, 0.00242601, -0.02048689],
        [-0.0143799, 0.00449301, -0.02558542],
        [-0.03790042, 0.0028049, -0.03321924],
        [0.07158022, -0.00913891, 0.03199915],
        [0.05194698, -0.00824762, 0.0556987],
        [0.02972924, -0.01368059, 0.07022282],
    ]
)
"""(16, 3) float64 [m], MANO frame, native joint order."""

# native joint index of the 21-keypoint order's non-tip points; tips are appended
_KP_FROM_NATIVE = [0, 13, 14, 15, None, 1, 2, 3, None, 4, 5, 6, None, 10, 11, 12, None, 7, 8, 9, None]
TIP_EXTRAPOLATION = 0.8
"""Template fingertip = joint3 + 0.8 * (joint3 - joint2): the distal phalanx is about
0.8x the middle one (the template table has no tip vertices)."""


def mano_template_keypoints() -> np.ndarray:
    """MANO template hand as 21 keypoints, (21, 3) float64 [m], MANO frame."""
    kp = np.zeros((21, 3))
    for i, j in enumerate(_KP_FROM_NATIVE):
        if j is not None:
            kp[i] = MANO_TEMPLATE_JOINTS[j]
    for tip in (4, 8, 12, 16, 20):
        kp[tip] = kp[tip - 1] + TIP_EXTRAPOLATION * (kp[tip - 1] - kp[tip - 2])
    return kp


def mano_wrist_rotation(keypoints: np.ndarray) -> np.ndarray:
    """Wrist-frame axes as rotation matrices, (..., 3, 3), columns x, y, z in the
    keypoints' frame. ``keypoints``: (..., 21, 3) [m]."""
    kp = np.asarray(keypoints, dtype=np.float64)
    if kp.shape[-2:] != (21, 3):
        raise ValueError(f"keypoints must have shape (..., 21, 3); got {kp.shape}")
    x = kp[..., 9, :] - kp[..., 0, :]
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    across = kp[..., 5, :] - kp[..., 13, :]
    y = across - np.sum(across * x, axis=-1, keepdims=True) * x
    y = y / np.linalg.norm(y, axis=-1, keepdims=True)
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=-1)


def mano_wrist_frame(keypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MANO wrist frame from 21 keypoints (definition in the module docstring).

    Args:
        keypoints: (..., 21, 3) positions [m].
    Returns:
        pos: (..., 3) float64, the wrist keypoint [m];
        quat: (..., 4) float64 unit quaternion (x, y, z, w) of the frame's rotation.
    """
    kp = np.asarray(keypoints, dtype=np.float64)
    rot = mano_wrist_rotation(kp)
    lead = rot.shape[:-2]
    quat = Rotation.from_matrix(rot.reshape(-1, 3, 3)).as_quat().reshape(*lead, 4)
    return kp[..., 0, :].copy(), quat


def kabsch(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation R (3, 3) and translation t (3,) minimising sum |R src_i + t - dst_i|^2.

    ``src``, ``dst``: (K, 3) corresponding points, K >= 3 not collinear.
    """
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    cs, cd = src.mean(0), dst.mean(0)
    h = (src - cs).T @ (dst - cd)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return r, cd - r @ cs


def fit_mano_wrist_to_root(robot_points: np.ndarray, mano_indices) -> tuple[np.ndarray, float]:
    """Palm alignment: the robot root pose in the MANO wrist frame.

    Args:
        robot_points: (K, 3) robot keypoints in the robot root frame [m] at a neutral pose.
        mano_indices: (K,) their 21-keypoint indices.
    Returns:
        pose: (7,) float64 (pos [m], quat xyzw) of the root frame in the template's MANO
            wrist frame, from a Kabsch fit (rotation + translation, no scale) of the
            robot points onto the template keypoints;
        rms: root-mean-square residual of the fit [m].
    """
    tmpl = mano_template_keypoints()
    rot_w = mano_wrist_rotation(tmpl)
    tmpl_in_wrist = (tmpl - tmpl[0]) @ rot_w  # row vectors: R^T p
    dst = tmpl_in_wrist[np.asarray(mano_indices)]
    r, t = kabsch(robot_points, dst)
    rms = float(np.sqrt(np.mean(np.sum((robot_points @ r.T + t - dst) ** 2, axis=1))))
    return np.concatenate([t, Rotation.from_matrix(r).as_quat()]), rms
