"""The exported computation of a state teacher, as one torch module (traced to ONNX or
TorchScript): observation normalizer, actor mean, clamp, the env's action filter and the
action -> PD-target mapping of `dexplore.sim.control.actions_to_targets` (wrist residual,
finger ranges, mimic joints).

Inputs (batch B, float32): ``obs`` (B, O) the raw observation row; ``prev_applied`` (B, C) the
filter's previous applied action (C = 6 + A); ``wrist_pose`` (B, 7) the palm's current pose
[m, quat xyzw, world]. Outputs: ``action`` (B, C) the policy's action in [-1, 1];
``applied`` (B, C) the filtered action (the next ``prev_applied``, and the ``prev_action`` block
of the next observation); ``wrist_target`` (B, 7) the palm target pose; ``finger_target``
(B, J) every finger joint's target [rad] (actuated and mimic, model order)."""

from __future__ import annotations

import torch
from torch import nn

INPUTS = ("obs", "prev_applied", "wrist_pose")
OUTPUTS = ("action", "applied", "wrist_target", "finger_target")


def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product of (B, 4) xyzw quaternions."""
    ax, ay, az, aw = a.unbind(-1)
    bx, by, bz, bw = b.unbind(-1)
    return torch.stack((aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                        aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz), -1)


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """(B, 3) vectors v rotated by (B, 4) unit xyzw quaternions q."""
    u, w = q[:, :3], q[:, 3:]
    t = 2.0 * torch.cross(u, v, dim=-1)
    return v + w * t + torch.cross(u, t, dim=-1)


def exp_map(r: torch.Tensor) -> torch.Tensor:
    """(B, 3) axis-angle vectors [rad] -> (B, 4) xyzw quaternions (identity below 1e-9 rad, as
    the control kernel)."""
    angle = torch.linalg.vector_norm(r, dim=-1, keepdim=True)
    big = angle > 1e-9
    safe = torch.where(big, angle, torch.ones_like(angle))
    q = torch.cat((r / safe * torch.sin(0.5 * safe), torch.cos(0.5 * safe)), -1)
    identity = torch.zeros_like(q)
    identity[:, 3] = 1.0
    return torch.where(big, q, identity)


class ActionTargets(nn.Module):
    """The post-processing of a policy's action, shared by every export: clamp to [-1, 1], the
    env's action filter and the action -> PD-target mapping (module docstring). ``layout`` is the
    hand's `dexplore.sim.HandLayout`; the scales [m, rad] and the frame ("root" or "world") are
    the run's SimConfig values; ``smoothing`` the run's EnvConfig.action_smoothing."""

    def __init__(self, layout, smoothing: float, pos_scale: float, rot_scale: float, wrist_frame: str):
        super().__init__()
        self.smoothing, self.pos_scale, self.rot_scale = float(smoothing), float(pos_scale), float(rot_scale)
        self.root_frame = wrist_frame == "root"
        slot = torch.as_tensor(layout.actuated_finger, dtype=torch.long)[torch.as_tensor(layout.mimic_driver,
                                                                                          dtype=torch.long)]
        lo = torch.as_tensor(layout.finger_lower, dtype=torch.float32)
        hi = torch.as_tensor(layout.finger_upper, dtype=torch.float32)
        self.register_buffer("channel", 6 + torch.as_tensor(layout.mimic_driver, dtype=torch.long))
        self.register_buffer("drv_lo", lo[slot].clone())
        self.register_buffer("drv_span", (hi[slot] - lo[slot]).clone())
        self.register_buffer("mult", torch.as_tensor(layout.mimic_mult, dtype=torch.float32))
        self.register_buffer("offset", torch.as_tensor(layout.mimic_offset, dtype=torch.float32))
        self.register_buffer("lo", lo)
        self.register_buffer("hi", hi)

    def forward(self, raw_action: torch.Tensor, prev_applied: torch.Tensor, wrist_pose: torch.Tensor):
        """(action, applied, wrist_target, finger_target) of the policy's unclipped action."""
        action = raw_action.clamp(-1.0, 1.0)
        a = self.smoothing
        applied = action if a >= 1.0 else a * action + (1.0 - a) * prev_applied
        c = applied.clamp(-1.0, 1.0)  # the control kernel clamps what it is given
        p_cur, q_cur = wrist_pose[:, :3], wrist_pose[:, 3:7]
        dp = c[:, 0:3] * self.pos_scale
        q_r = exp_map(c[:, 3:6] * self.rot_scale)
        if self.root_frame:
            p_t, q_t = p_cur + quat_rotate(q_cur, dp), quat_mul(q_cur, q_r)
        else:
            p_t, q_t = p_cur + dp, quat_mul(q_r, q_cur)
        drive = self.drv_lo + 0.5 * (c[:, self.channel] + 1.0) * self.drv_span
        fingers = torch.minimum(torch.maximum(self.mult * drive + self.offset, self.lo), self.hi)
        return action, applied, torch.cat((p_t, q_t), -1), fingers


class TeacherGraph(nn.Module):
    """See the module docstring; the arguments after ``policy`` are `ActionTargets`'."""

    def __init__(self, policy: nn.Module, layout, smoothing: float, pos_scale: float, rot_scale: float,
                 wrist_frame: str):
        super().__init__()
        self.policy = policy
        self.targets = ActionTargets(layout, smoothing, pos_scale, rot_scale, wrist_frame)

    def forward(self, obs: torch.Tensor, prev_applied: torch.Tensor, wrist_pose: torch.Tensor):
        return self.targets(self.policy(obs), prev_applied, wrist_pose)
