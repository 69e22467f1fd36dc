"""The floating wrist's velocity as a world twist and back.

The wrist is 3 slides along the axes of its parent frame ``X_p`` then hinges Rx(rx) Ry(ry)
Rz(rz) about the palm origin (`dexplore.sim.control.wrist_rotation`). Its 6 joint rates map to
the palm origin's linear velocity ``v = R_p qd_slide`` and the palm's angular velocity
``omega = R_p (e_x rx' + Rx e_y ry' + Rx Ry e_z rz')`` (both world frame). The twist is what the
start cache keeps: unlike the hinge rates it does not depend on which of the two Euler solutions
a reset picks for the same palm rotation.
"""

from __future__ import annotations

import warp as wp


@wp.func
def hinge_rates_to_omega(rx: float, ry: float, rates: wp.vec3) -> wp.vec3:
    """Angular velocity [rad/s] in the wrist parent frame of hinge rates (rx', ry', rz') at (rx, ry)."""
    ca, sa, cb, sb = wp.cos(rx), wp.sin(rx), wp.cos(ry), wp.sin(ry)
    return wp.vec3(rates[0] + sb * rates[2], ca * rates[1] - sa * cb * rates[2], sa * rates[1] + ca * cb * rates[2])


@wp.func
def omega_to_hinge_rates(rx: float, ry: float, omega: wp.vec3) -> wp.vec3:
    """Hinge rates [rad/s] giving the parent-frame angular velocity ``omega`` at (rx, ry); the
    inverse of `hinge_rates_to_omega` (|cos ry| is floored at 1e-6: at the gimbal lock the
    split between rx' and rz' is not defined)."""
    ca, sa, cb, sb = wp.cos(rx), wp.sin(rx), wp.cos(ry), wp.sin(ry)
    if wp.abs(cb) < 1.0e-6:
        cb = wp.where(cb < 0.0, -1.0e-6, 1.0e-6)
    rb = ca * omega[1] + sa * omega[2]
    rc = (ca * omega[2] - sa * omega[1]) / cb
    return wp.vec3(omega[0] - sb * rc, rb, rc)


@wp.kernel(enable_backward=False)
def read_wrist_velocity(
    joint_q: wp.array[float],  # state.joint_q, world-major, nq per world
    joint_qd: wp.array[float],  # state.joint_qd, world-major, nqd per world
    nq: int,
    nqd: int,
    wrist_q: int,  # first wrist coordinate (= DOF) in a world
    wrist_X_p: wp.transform,  # wrist joint parent frame (world)
    # outputs
    wrist_vel: wp.array2d[float],  # (N, 6) palm origin linear [m/s], angular [rad/s], world
):
    """One thread = one world: the wrist's joint rates as the palm's world twist."""
    w = wp.tid()
    q0 = w * nq + wrist_q
    d0 = w * nqd + wrist_q
    q_p = wp.transform_get_rotation(wrist_X_p)
    v = wp.quat_rotate(q_p, wp.vec3(joint_qd[d0], joint_qd[d0 + 1], joint_qd[d0 + 2]))
    rates = wp.vec3(joint_qd[d0 + 3], joint_qd[d0 + 4], joint_qd[d0 + 5])
    om = wp.quat_rotate(q_p, hinge_rates_to_omega(joint_q[q0 + 3], joint_q[q0 + 4], rates))
    for i in range(3):
        wrist_vel[w, i] = v[i]
        wrist_vel[w, 3 + i] = om[i]
