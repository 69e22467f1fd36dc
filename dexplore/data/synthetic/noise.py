"""Optional MoCap-like corruption of a clean synthetic reference (off in the clean corpus)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dexplore.data.reference import Reference

__all__ = ["MocapNoise", "apply_noise"]


@dataclass(frozen=True)
class MocapNoise:
    """Error model; every term is off at 0."""

    jitter: float = 0.0
    """Std of i.i.d. Gaussian noise added to every keypoint, every frame [m]."""
    penetration_offset: float = 0.0
    """Length of one constant random offset added to all keypoints of the sequence (a hand
    fit that sits into or off the object) [m]."""
    time_offset: int = 0
    """Hand-object desynchronisation: the object trajectory lags the hand by this many
    frames (negative: leads), edges held."""

    def validate(self) -> None:
        if self.jitter < 0 or self.penetration_offset < 0:
            raise ValueError("MocapNoise.jitter and penetration_offset must be >= 0")

    @property
    def enabled(self) -> bool:
        return bool(self.jitter or self.penetration_offset or self.time_offset)


def apply_noise(ref: Reference, noise: MocapNoise, rng: np.random.Generator) -> Reference:
    """A copy of ``ref`` corrupted by ``noise``. Keypoints change but joint rotations do not,
    as in real MoCap fits (keypoints and rotations then disagree slightly)."""
    noise.validate()
    kp = ref.keypoints.astype(np.float64)
    if noise.jitter:
        kp = kp + rng.normal(scale=noise.jitter, size=kp.shape)
    if noise.penetration_offset:
        d = rng.normal(size=3)
        kp = kp + noise.penetration_offset * d / np.linalg.norm(d)
    obj_p, obj_q = ref.object_pos, ref.object_quat
    if noise.time_offset:
        idx = np.clip(np.arange(ref.num_frames) - noise.time_offset, 0, ref.num_frames - 1)
        obj_p, obj_q = obj_p[idx], obj_q[idx]
    meta = dict(ref.meta)
    meta["noise"] = {"jitter": noise.jitter, "penetration_offset": noise.penetration_offset, "time_offset": noise.time_offset}
    return ref.replace(keypoints=kp, object_pos=obj_p, object_quat=obj_q, meta=meta)
