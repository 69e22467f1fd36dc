"""Warp kernels: policy actions -> PD targets (wrist residual, finger targets, mimic joints).

Action layout, one row per world, float32 (N, 6 + A), every entry in [-1, 1] (clamped):
  [0:3]   wrist position residual, x `wrist_pos_scale` [m], in the wrist's own (root) frame:
          target position = current position + R_current * residual (`wrist_frame` "root",
          the default), or in the world frame (target = current + residual, "world")
  [3:6]   wrist rotation residual, axis-angle (exponential map), x `wrist_rot_scale` [rad]:
          target rotation = current rotation * exp(residual) ("root": about the wrist's own
          axes) or exp(residual) * current rotation ("world")
The policy observes everything in the root frame (`dexplore_kernels.observations`), where
the root's world heading is not observable, so a root-frame residual is the one it can map
from what it sees; scripted controllers that think in world coordinates use "world".
  [6:6+A] actuated finger joints, -1 = lower limit, +1 = upper limit (absolute targets)
Mimic joints get target = multiplier * driver target + offset, clamped to their range.
"""

from __future__ import annotations

import warp as wp

PI = wp.constant(3.14159265358979)
TWO_PI = wp.constant(6.28318530717959)


@wp.func
def unwrap_near(x: float, ref: float) -> float:
    """x shifted by a multiple of 2 pi to lie within pi of ref."""
    return x + TWO_PI * wp.round((ref - x) / TWO_PI)


@wp.func
def wrist_rotation(q_p: wp.quat, rx: float, ry: float, rz: float) -> wp.quat:
    """World rotation of the wrist body: parent frame * Rx(rx) * Ry(ry) * Rz(rz) (the hinge order)."""
    qx = wp.quat_from_axis_angle(wp.vec3(1.0, 0.0, 0.0), rx)
    qy = wp.quat_from_axis_angle(wp.vec3(0.0, 1.0, 0.0), ry)
    qz = wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), rz)
    return q_p * qx * qy * qz


@wp.func
def wrist_hinge_angles(q_p: wp.quat, q_world: wp.quat, ref: wp.vec3) -> wp.vec3:
    """Hinge angles (rx, ry, rz) with parent * Rx Ry Rz = q_world, of the two Euler solutions
    the one closest to `ref` after unwrapping each angle to within pi of ref."""
    m = wp.quat_to_matrix(wp.quat_inverse(q_p) * q_world)
    sb = wp.clamp(m[0, 2], -1.0, 1.0)
    b = wp.asin(sb)
    if wp.sqrt(m[1, 2] * m[1, 2] + m[2, 2] * m[2, 2]) < 1.0e-4:
        # gimbal lock (ry = +-pi/2): only rx + rz (ry > 0) or rz - rx (ry < 0) is defined; keep rx
        phi = wp.atan2(m[1, 0], m[1, 1])
        a = ref[0]
        c = phi - a
        if sb < 0.0:
            c = phi + a
        return wp.vec3(a, unwrap_near(b, ref[1]), unwrap_near(c, ref[2]))
    a = wp.atan2(-m[1, 2], m[2, 2])
    c = wp.atan2(-m[0, 1], m[0, 0])
    s1 = wp.vec3(unwrap_near(a, ref[0]), unwrap_near(b, ref[1]), unwrap_near(c, ref[2]))
    s2 = wp.vec3(unwrap_near(a + PI, ref[0]), unwrap_near(PI - b, ref[1]), unwrap_near(c + PI, ref[2]))
    if wp.length_sq(s2 - ref) < wp.length_sq(s1 - ref):
        return s2
    return s1


@wp.kernel(enable_backward=False)
def actions_to_targets(
    actions: wp.array2d[float],  # (N, 6 + A) in [-1, 1]
    joint_q: wp.array[float],  # state.joint_q, world-major, nq per world
    nq: int,
    wrist_q: int,  # first wrist coordinate in a world
    wrist_X_p: wp.transform,  # wrist joint parent frame (world)
    finger_q: wp.array[wp.int32],  # (J,) local coordinate of each finger joint
    finger_lower: wp.array[float],  # (J,) [rad]
    finger_upper: wp.array[float],  # (J,) [rad]
    actuated_finger: wp.array[wp.int32],  # (A,) finger slot of each action channel
    mimic_driver: wp.array[wp.int32],  # (J,) action channel driving finger slot j
    mimic_mult: wp.array[float],  # (J,)
    mimic_offset: wp.array[float],  # (J,)
    pos_scale: float,  # [m] at |a| = 1
    rot_scale: float,  # [rad] at |a| = 1
    root_frame: int,  # 1: residuals in the wrist's own frame, 0: in the world frame
    # outputs
    joint_target_q: wp.array[float],  # control.joint_target_q, world-major, nq per world
):
    """One thread = one world: wrist residual targets (6 wrist coordinates) and all J finger
    targets (actuated + mimic) of world w."""
    w = wp.tid()
    base = w * nq + wrist_q
    q_p = wp.transform_get_rotation(wrist_X_p)
    dp = wp.vec3(actions[w, 0], actions[w, 1], actions[w, 2])
    dr = wp.vec3(actions[w, 3], actions[w, 4], actions[w, 5])
    for i in range(3):
        dp[i] = wp.clamp(dp[i], -1.0, 1.0) * pos_scale
        dr[i] = wp.clamp(dr[i], -1.0, 1.0) * rot_scale
    cur = wp.vec3(joint_q[base + 3], joint_q[base + 4], joint_q[base + 5])
    q_cur = wrist_rotation(q_p, cur[0], cur[1], cur[2])
    if root_frame != 0:
        dp = wp.quat_rotate(q_cur, dp)
    # slides live in the parent frame of the wrist joint
    dp_local = wp.quat_rotate_inv(q_p, dp)
    for i in range(3):
        joint_target_q[base + i] = joint_q[base + i] + dp_local[i]
    angle = wp.length(dr)
    q_t = q_cur
    if angle > 1.0e-9:
        q_r = wp.quat_from_axis_angle(dr / angle, angle)
        if root_frame != 0:
            q_t = q_cur * q_r
        else:
            q_t = q_r * q_cur
    ang = wrist_hinge_angles(q_p, q_t, cur)
    for i in range(3):
        joint_target_q[base + 3 + i] = ang[i]

    n_f = finger_q.shape[0]
    for j in range(n_f):
        ch = mimic_driver[j]
        s = actuated_finger[ch]
        a = wp.clamp(actions[w, 6 + ch], -1.0, 1.0)
        t_drv = finger_lower[s] + 0.5 * (a + 1.0) * (finger_upper[s] - finger_lower[s])
        t = wp.clamp(mimic_mult[j] * t_drv + mimic_offset[j], finger_lower[j], finger_upper[j])
        joint_target_q[w * nq + finger_q[j]] = t


@wp.kernel(enable_backward=False)
def finger_q_to_actions(
    mask: wp.array[wp.int32],  # (N,) 1 = reset this world
    joint_q: wp.array[float],  # world-major, nq per world
    nq: int,
    finger_q: wp.array[wp.int32],
    finger_lower: wp.array[float],
    finger_upper: wp.array[float],
    actuated_finger: wp.array[wp.int32],
    # outputs
    actions: wp.array2d[float],  # (N, 6 + A)
):
    """One thread = one world: if masked, the action row that holds the current pose
    (zero wrist residual, finger channels = normalized current actuated joint positions)."""
    w = wp.tid()
    if mask[w] == 0:
        return
    for i in range(6):
        actions[w, i] = 0.0
    for ch in range(actuated_finger.shape[0]):
        s = actuated_finger[ch]
        span = finger_upper[s] - finger_lower[s]
        x = joint_q[w * nq + finger_q[s]]
        actions[w, 6 + ch] = wp.clamp(2.0 * (x - finger_lower[s]) / span - 1.0, -1.0, 1.0)


@wp.kernel(enable_backward=False)
def pose_targets_to_joint_targets(
    wrist_target: wp.array2d[float],  # (N, 7) palm target pose, pos [m] + quat xyzw, world
    finger_target: wp.array2d[float],  # (N, J) finger joint targets [rad], model order
    joint_q: wp.array[float],  # state.joint_q, world-major, nq per world
    nq: int,
    wrist_q: int,
    wrist_X_p: wp.transform,
    finger_q: wp.array[wp.int32],
    finger_lower: wp.array[float],
    finger_upper: wp.array[float],
    # outputs
    joint_target_q: wp.array[float],
):
    """One thread = one world: the PD targets of a palm pose target and finger targets (what a
    deployed controller commands): slides at the target position in the wrist's parent frame,
    hinge angles of the target rotation nearest the current ones (as `actions_to_targets` picks
    them), fingers clamped to their ranges."""
    w = wp.tid()
    base = w * nq + wrist_q
    p = wp.vec3(wrist_target[w, 0], wrist_target[w, 1], wrist_target[w, 2])
    q = wp.normalize(wp.quat(wrist_target[w, 3], wrist_target[w, 4], wrist_target[w, 5], wrist_target[w, 6]))
    lin = wp.transform_point(wp.transform_inverse(wrist_X_p), p)
    cur = wp.vec3(joint_q[base + 3], joint_q[base + 4], joint_q[base + 5])
    ang = wrist_hinge_angles(wp.transform_get_rotation(wrist_X_p), q, cur)
    for i in range(3):
        joint_target_q[base + i] = lin[i]
        joint_target_q[base + 3 + i] = ang[i]
    for j in range(finger_q.shape[0]):
        joint_target_q[w * nq + finger_q[j]] = wp.clamp(finger_target[w, j], finger_lower[j], finger_upper[j])
