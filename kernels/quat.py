"""Small rotation helpers (``@wp.func``) shared by the frame, reward and observation kernels.

Quaternions are ``wp.quat`` in (x, y, z, w) order, unit length.
"""

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})

__all__ = ["quat_geodesic", "quat_heading", "rot6d_col0", "rot6d_col1", "quat_to_axis_angle"]


@wp.func
def quat_geodesic(q0: wp.quat, q1: wp.quat) -> float:
    """Angle [rad, 0..pi] of the rotation taking ``q0`` to ``q1`` (sign of either quat ignored)."""
    d = wp.abs(wp.dot(q0, q1))
    return 2.0 * wp.acos(wp.min(d, 1.0))


@wp.func
def quat_heading(q: wp.quat) -> wp.quat:
    """Yaw-only part of ``q``: rotation about world +z that takes world +x to the xy-projection of
    ``q``'s local +x axis (identity when that axis is vertical)."""
    fwd = wp.quat_rotate(q, wp.vec3(1.0, 0.0, 0.0))
    n = wp.sqrt(fwd[0] * fwd[0] + fwd[1] * fwd[1])
    if n < 1.0e-6:
        return wp.quat_identity()
    yaw = wp.atan2(fwd[1], fwd[0])
    return wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), yaw)


@wp.func
def rot6d_col0(q: wp.quat) -> wp.vec3:
    """First column of the rotation matrix of ``q`` (first half of the 6D rotation encoding)."""
    return wp.quat_rotate(q, wp.vec3(1.0, 0.0, 0.0))


@wp.func
def rot6d_col1(q: wp.quat) -> wp.vec3:
    """Second column of the rotation matrix of ``q`` (second half of the 6D encoding)."""
    return wp.quat_rotate(q, wp.vec3(0.0, 1.0, 0.0))


@wp.func
def quat_to_axis_angle(q: wp.quat) -> wp.vec3:
    """Rotation vector (axis * angle, angle in [0, pi]) of ``q``: the log map, hemisphere w >= 0."""
    s = 1.0
    if q[3] < 0.0:
        s = -1.0
    v = wp.vec3(q[0], q[1], q[2]) * s
    n = wp.length(v)
    if n < 1.0e-8:
        return v * 2.0
    angle = 2.0 * wp.atan2(n, q[3] * s)
    return v * (angle / n)
