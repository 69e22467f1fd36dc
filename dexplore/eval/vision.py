"""The paper's vision-policy metrics (Table 2), computed from per-step rollout arrays (NumPy only).
They need no reference beyond the rollout's own start, so they judge any policy, state or vision,
with full or sparse goals.

- **Contact ratio** [%]: the share of a rollout's control steps in which the hand touches the
  object (any hand contact body within the world's contact distance, `HandObjectWorld.contacts`).
- **Vision success** (the paper: "maintaining stable hand-object contact over a duration and
  returning the object to the table"): the rollout did not diverge; it holds contact for at
  least ``min_hold_s`` without a break, during which the object rises at least ``min_lift`` [m]
  above its start height (so a hand resting on a lying object does not count); and at its last
  step the object is back on the table: its height within ``rest_tolerance`` [m] of its start
  height and its speed below ``rest_speed`` [m/s].

Defaults: 0.5 s of contact (15 steps at 30 Hz, long enough that a brush or a bounce does not
count), 3 cm of lift (above the 2 cm a pushed object rocks by), 2 cm and 0.1 m/s at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["VisionCriteria", "VisionResult", "vision_result", "vision_summary"]


@dataclass(frozen=True)
class VisionCriteria:
    """Thresholds of the vision success (module docstring)."""

    min_hold_s: float = 0.5
    """Contact held without a break for at least this long [s]."""
    min_lift: float = 0.03
    """Object rise above its start height during that hold [m] (0: no lift needed)."""
    rest_tolerance: float = 0.02
    """At the last step, |object height - start height| at most this [m]."""
    rest_speed: float = 0.1
    """At the last step, object speed below this [m/s]."""

    def validate(self) -> "VisionCriteria":
        for name in ("min_hold_s", "rest_tolerance", "rest_speed"):
            if not getattr(self, name) > 0:
                raise ValueError(f"VisionCriteria.{name} must be > 0, got {getattr(self, name)}")
        if self.min_lift < 0:
            raise ValueError(f"VisionCriteria.min_lift must be >= 0, got {self.min_lift}")
        return self


@dataclass(frozen=True)
class VisionResult:
    contact_ratio: float
    """Share of steps with hand-object contact, in [0, 1]."""
    longest_hold_s: float
    """Longest unbroken contact [s]."""
    success: bool


def vision_result(contact: np.ndarray, object_z: np.ndarray, object_speed: np.ndarray, start_z: float, dt: float,
                  criteria: VisionCriteria = VisionCriteria(), diverged: bool = False) -> VisionResult:
    """Vision metrics of one rollout.

    Args:
        contact: (T,) bool, hand touches the object at step t; object_z: (T,) object height [m];
        object_speed: (T,) object linear speed [m/s]; start_z: object height at the rollout's start
        [m]; dt: control step [s].
    """
    contact = np.asarray(contact, bool)
    z, speed = np.asarray(object_z, np.float64), np.asarray(object_speed, np.float64)
    if contact.ndim != 1 or z.shape != contact.shape or speed.shape != contact.shape or not len(contact):
        raise ValueError(f"vision_result: contact, object_z and object_speed must be (T,) with T > 0, got "
                         f"{contact.shape}, {z.shape}, {speed.shape}")
    need = int(np.ceil(criteria.min_hold_s / dt - 1e-9))
    longest, held = 0, False
    t = 0
    while t < len(contact):
        if not contact[t]:
            t += 1
            continue
        end = t
        while end < len(contact) and contact[end]:
            end += 1
        longest = max(longest, end - t)
        if end - t >= need and z[t:end].max() - start_z >= criteria.min_lift:
            held = True
        t = end
    at_rest = abs(z[-1] - start_z) <= criteria.rest_tolerance and speed[-1] < criteria.rest_speed
    return VisionResult(contact_ratio=float(contact.mean()), longest_hold_s=longest * dt,
                        success=bool(held and at_rest and not diverged))


def vision_summary(results: list[VisionResult]) -> dict:
    """Pooled over rollouts: contact ratio [%] (mean of the per-rollout ratios) and vision
    success rate [%]."""
    if not results:
        raise ValueError("vision_summary needs at least one rollout")
    return {"contact_ratio": 100.0 * float(np.mean([r.contact_ratio for r in results])),
            "vision_success_rate": 100.0 * float(np.mean([r.success for r in results]))}
