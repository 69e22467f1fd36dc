"""Velocities derived from a reference's positions and orientations (finite differences).

The format stores poses only; these give the matching linear and angular velocities at
every frame (central differences inside, one-sided at the two ends)."""

from __future__ import annotations

import numpy as np

from dexplore.data.rotations import quat_conj, quat_mul, quat_to_axis_angle

__all__ = ["linear_velocity", "angular_velocity", "finite_difference"]


def finite_difference(x: np.ndarray, fps: float, order: int = 1) -> np.ndarray:
    """``order``-th time derivative of x (T, ...) sampled at ``fps`` [Hz], same shape, float64,
    by repeated ``np.gradient`` (second-order central differences inside)."""
    x = np.asarray(x, np.float64)
    if x.shape[0] < 2:
        return np.zeros_like(x)
    for _ in range(order):
        x = np.gradient(x, 1.0 / fps, axis=0)
    return x


def linear_velocity(pos: np.ndarray, fps: float) -> np.ndarray:
    """Velocity [m/s] (T, ..., 3) of positions pos (T, ..., 3) [m]."""
    return finite_difference(pos, fps, 1)


def angular_velocity(quat: np.ndarray, fps: float, *, local: bool = False) -> np.ndarray:
    """Angular velocity [rad/s] (T, ..., 3) of unit quaternions quat (T, ..., 4) xyzw.

    World-frame (``local=False``): omega_t = log(q_{t+1} q_{t-1}^-1) / (2 dt), one-sided at the
    ends; ``local=True`` gives it in the rotating frame, log(q_{t-1}^-1 q_{t+1}) / (2 dt). The
    log takes the short arc, so the sign of each stored quaternion does not matter."""
    q = np.asarray(quat, np.float64)
    t = q.shape[0]
    if t < 2:
        return np.zeros(q.shape[:-1] + (3,))
    nxt = np.concatenate([q[1:], q[-1:]], axis=0)
    prv = np.concatenate([q[:1], q[:-1]], axis=0)
    steps = np.full((t,) + (1,) * (q.ndim - 1), 2.0)
    steps[0] = steps[-1] = 1.0
    rel = quat_mul(quat_conj(prv), nxt) if local else quat_mul(nxt, quat_conj(prv))
    return quat_to_axis_angle(rel) * (fps / steps)
