"""The exported computation of a vision student, as one torch module (traced to ONNX or
TorchScript): its input normalizers, the PointNet++ encoder (farthest-point sampling and ball
query included, as plain tensor ops), the prior, the latent z = mu_p + exp(0.5 logvar_p) eps,
the decoder with the goal mask tokens, then `graph.ActionTargets` (clamp, the env's action
filter, wrist residual, finger ranges, mimic joints). The encoder q(z | priv) is not exported.

Inputs (batch B, float32): ``proprio`` (B, Dp) the raw proprioception row
(`dexplore_kernels.student_layout`); ``points`` (B, N, 3) [m] the cloud in the camera config's
frame; ``point_mask`` (B, N) 1 = filled slot, 0 = empty; ``goals`` (B, G) the raw goal groups
concatenated in `dexplore.env.student_obs.GOAL_GROUPS` order; ``goal_mask`` (B, 3) 1 = that
group given, 0 = its mask token used; ``eps`` (B, latent) the episode's latent noise (zeros: the
prior mean); ``prev_applied`` (B, C) and ``wrist_pose`` (B, 7) as the teacher's graph. Outputs
as the teacher's: ``action``, ``applied``, ``wrist_target``, ``finger_target``."""

from __future__ import annotations

import torch
from torch import nn

from .graph import OUTPUTS, ActionTargets

__all__ = ["StudentGraph", "STUDENT_INPUTS", "OUTPUTS", "PointsPart", "HeadPart"]

STUDENT_INPUTS = ("proprio", "points", "point_mask", "goals", "goal_mask", "eps", "prev_applied", "wrist_pose")


class StudentGraph(nn.Module):
    """See the module docstring. ``student`` a `StudentPolicy` (eval mode); the rest as
    `ActionTargets`."""

    def __init__(self, student: nn.Module, layout, smoothing: float, pos_scale: float, rot_scale: float,
                 wrist_frame: str):
        super().__init__()
        if student.cfg.point_channels:
            raise ValueError("StudentGraph: students with per-point features are not exported (point_channels > 0)")
        self.student = student
        self.goal_sizes = [student.goal_dims[g] for g in student.goal_names]
        self.targets = ActionTargets(layout, smoothing, pos_scale, rot_scale, wrist_frame)

    def raw_action(self, proprio, points, point_mask, goals, goal_mask, eps) -> torch.Tensor:
        """The student's unclipped action, as `StudentPolicy.act` on the split inputs."""
        s = self.student
        parts = torch.split(goals, self.goal_sizes, dim=1)
        g = {name: parts[i] for i, name in enumerate(s.goal_names)}
        return s.act(proprio, points, point_mask > 0.5, g, goal_mask > 0.5, eps)

    def forward(self, proprio, points, point_mask, goals, goal_mask, eps, prev_applied, wrist_pose):
        return self.targets(self.raw_action(proprio, points, point_mask, goals, goal_mask, eps), prev_applied,
                            wrist_pose)


class PointsPart(nn.Module):
    """The PointNet++ encoder alone: (points, point_mask) -> point feature (B, F); for timing by part."""

    def __init__(self, student: nn.Module):
        super().__init__()
        self.student = student

    def forward(self, points, point_mask):
        return self.student.points(points, point_mask > 0.5)


class HeadPart(nn.Module):
    """Everything after the PointNet++ encoder: (proprio, point feature, goals, goal_mask, eps,
    prev_applied, wrist_pose) -> the graph's outputs; for timing by part."""

    def __init__(self, graph: StudentGraph):
        super().__init__()
        self.graph = graph

    def forward(self, proprio, feature, goals, goal_mask, eps, prev_applied, wrist_pose):
        s = self.graph.student
        proprio_n = s.proprio_norm(proprio)
        mu, logvar = s.prior_dist(proprio_n, feature)
        z = mu + (0.5 * logvar).exp() * eps
        parts = torch.split(goals, self.graph.goal_sizes, dim=1)
        g = {name: parts[i] for i, name in enumerate(s.goal_names)}
        raw = s.decode(z, proprio_n, feature, s.goal_input(g, goal_mask > 0.5))
        return self.graph.targets(raw, prev_applied, wrist_pose)

