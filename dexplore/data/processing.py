"""Reference processing: resampling to the control rate, trimming, left/right mirroring,
temporal smoothing."""

from __future__ import annotations

import numpy as np

from dexplore.data.reference import Reference, ReferenceError
from dexplore.data.rotations import quat_mul, quat_slerp

__all__ = ["CONTROL_FPS", "resample", "trim", "trim_seconds", "mirror", "mirror_quat", "smooth"]

CONTROL_FPS = 30.0
"""Default control rate [Hz] (the paper's)."""

_WORLD_MIRROR = np.array([1.0, -1.0, 1.0])
"""Mirroring plane: the world x-z plane (y -> -y)."""
_MANO_MIRROR = np.array([-1.0, 1.0, 1.0])
"""MANO's left hand is its right hand reflected across the model's own y-z plane (x -> -x)."""


def resample(ref: Reference, fps: float = CONTROL_FPS) -> Reference:
    """Resample ``ref`` to ``fps`` [Hz] over the same time span.

    Output frames are at t = k / fps for k = 0 .. floor(duration * fps); positions
    (keypoints, object position) are interpolated linearly, rotations (joint rotations,
    object orientation) by slerp. A one-frame reference stays one frame."""
    if not fps > 0:
        raise ReferenceError(f"reference {ref.name!r}: resample fps must be > 0, got {fps!r}")
    if np.isclose(fps, ref.fps):
        return ref
    n_out = int(np.floor(ref.duration * fps + 1e-6)) + 1
    x = np.arange(n_out) / fps * ref.fps  # fractional input frame of each output frame
    i0 = np.clip(np.floor(x).astype(np.int64), 0, max(ref.num_frames - 2, 0))
    i1 = np.minimum(i0 + 1, ref.num_frames - 1)
    u = np.clip(x - i0, 0.0, 1.0)

    def lerp(a: np.ndarray) -> np.ndarray:
        uu = u.reshape((-1,) + (1,) * (a.ndim - 1))
        return (1.0 - uu) * a[i0] + uu * a[i1]

    def slerp(q: np.ndarray) -> np.ndarray:
        uu = u.reshape((-1,) + (1,) * (q.ndim - 2))
        return quat_slerp(q[i0], q[i1], uu)

    meta = dict(ref.meta)
    meta.setdefault("source_fps", ref.fps)
    return ref.replace(
        keypoints=lerp(ref.keypoints),
        joint_rotations=slerp(ref.joint_rotations),
        object_pos=lerp(ref.object_pos),
        object_quat=slerp(ref.object_quat),
        fps=float(fps),
        meta=meta,
    )


def trim(ref: Reference, start: int = 0, stop: int | None = None) -> Reference:
    """Frames ``start:stop`` (Python slice semantics, negative indices allowed)."""
    idx = np.arange(ref.num_frames)[slice(start, stop)]
    if idx.size == 0:
        raise ReferenceError(
            f"reference {ref.name!r}: trim [{start}:{stop}] of {ref.num_frames} frames is empty"
        )
    sl = slice(int(idx[0]), int(idx[-1]) + 1)
    return ref.replace(
        keypoints=ref.keypoints[sl],
        joint_rotations=ref.joint_rotations[sl],
        object_pos=ref.object_pos[sl],
        object_quat=ref.object_quat[sl],
    )


def trim_seconds(ref: Reference, t0: float = 0.0, t1: float | None = None) -> Reference:
    """Frames whose time t = k / fps lies in [t0, t1] [s] (``t1=None``: to the end)."""
    t = ref.times
    keep = np.flatnonzero((t >= t0 - 1e-9) & ((t <= t1 + 1e-9) if t1 is not None else True))
    if keep.size == 0:
        raise ReferenceError(
            f"reference {ref.name!r}: time range [{t0}, {t1}] s holds no frame (duration {ref.duration:.3f} s)"
        )
    return trim(ref, int(keep[0]), int(keep[-1]) + 1)


def _reflect_quat(q: np.ndarray, diag: np.ndarray) -> np.ndarray:
    """Quaternion of S R S for S = diag(diag), a reflection: the axis is a pseudovector,
    so it maps to det(S) * S * axis = -S axis, the angle is unchanged."""
    q = np.asarray(q, np.float64)
    return np.concatenate([-diag * q[..., :3], q[..., 3:]], axis=-1)


def mirror_quat(q: np.ndarray) -> np.ndarray:
    """World-mirrored orientation S R S (S: y -> -y) for quaternions (..., 4)."""
    return _reflect_quat(q, _WORLD_MIRROR)


def mirror(ref: Reference) -> Reference:
    """Reflect the whole scene across the world x-z plane (y -> -y) and swap the hand side.

    - keypoints, object position: p' = S p with S = diag(1, -1, 1);
    - local joint rotations (1-15): R' = M R M with M = diag(-1, 1, 1), because MANO's left
      hand model is the right one reflected across its own y-z plane (this is the usual
      "negate the y and z of the axis-angle" rule);
    - wrist (joint 0, global): R' = S R M, which maps the left model onto the mirrored hand;
    - object orientation: R' = S R S, i.e. the mirrored scene shows the object mesh reflected
      across its own x-z plane. That is the same mesh for objects symmetric in their local y
      (all bundled ones placed upright or lying along x); for others the mirrored reference
      needs the mirrored mesh, so ``meta["mirrored"]`` records the flip.
    """
    rot = ref.joint_rotations.astype(np.float64)
    out_rot = _reflect_quat(rot, _MANO_MIRROR)
    # S R M = (S R S)(S M) and S M = diag(-1, -1, 1) = rotation by pi about z
    rz_pi = np.array([0.0, 0.0, 1.0, 0.0])
    out_rot[:, 0] = quat_mul(_reflect_quat(rot[:, 0], _WORLD_MIRROR), rz_pi)
    meta = dict(ref.meta)
    meta["mirrored"] = not bool(meta.get("mirrored", False))
    return ref.replace(
        keypoints=ref.keypoints * _WORLD_MIRROR.astype(np.float32),
        joint_rotations=out_rot,
        object_pos=ref.object_pos * _WORLD_MIRROR.astype(np.float32),
        object_quat=_reflect_quat(ref.object_quat, _WORLD_MIRROR),
        side="left" if ref.side == "right" else "right",
        name=ref.name + "_mirrored" if not ref.name.endswith("_mirrored") else ref.name[: -len("_mirrored")],
        meta=meta,
    )


def _smooth_quat(q: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian-smoothed unit quaternions (T, ..., 4): signs made continuous along T first (q and
    -q are one rotation), then filtered per component and renormalised."""
    from scipy.ndimage import gaussian_filter1d

    q = np.asarray(q, np.float64).copy()
    for t in range(1, len(q)):
        flip = np.sum(q[t] * q[t - 1], axis=-1) < 0
        q[t][flip] *= -1.0
    out = gaussian_filter1d(q, sigma, axis=0, mode="nearest")
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def smooth(ref: Reference, sigma: float) -> Reference:
    """``ref`` low-pass filtered in time: a Gaussian of standard deviation ``sigma`` [s] over the
    keypoints and object position, and over the (sign-aligned, renormalised) quaternions; the
    ends are extended with their first/last frame. Real MoCap carries frame-to-frame noise that
    the jitter figure of the quality report (a third difference) magnifies by fps^3; a sigma of
    a few frames (0.03-0.05 s at 30 Hz) removes it and keeps the motion. ``sigma = 0``: ``ref``
    unchanged. ``meta["smoothing_sigma"]`` records the value."""
    from scipy.ndimage import gaussian_filter1d

    if not (np.isfinite(sigma) and sigma >= 0):
        raise ReferenceError(f"reference {ref.name!r}: smoothing sigma must be >= 0 [s], got {sigma!r}")
    if sigma == 0 or ref.num_frames < 2:
        return ref
    frames = sigma * ref.fps
    filt = lambda a: gaussian_filter1d(np.asarray(a, np.float64), frames, axis=0, mode="nearest")
    return ref.replace(
        keypoints=filt(ref.keypoints),
        object_pos=filt(ref.object_pos),
        joint_rotations=_smooth_quat(ref.joint_rotations, frames),
        object_quat=_smooth_quat(ref.object_quat, frames),
        meta={**ref.meta, "smoothing_sigma": float(sigma)},
    )
