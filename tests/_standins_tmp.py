"""TEMPORARY private stand-ins for parts A and B (until vision-camera / vision-student land in
main): installed into sys.modules by the distillation tests only. To be deleted on merge."""

from __future__ import annotations

import sys
import types
from dataclasses import dataclass
from math import pi

import numpy as np
import torch
import torch.nn as nn
import warp as wp


@dataclass(frozen=True)
class CameraConfig:
    width: int = 64
    height: int = 64
    radius_range: tuple[float, float] = (0.5, 0.8)
    elevation_range: tuple[float, float] = (0.5, 1.2)
    azimuth_range: tuple[float, float] = (-pi, pi)
    look_at: tuple[float, float, float] = (0.0, 0.0, 0.1)
    point_noise: float = 0.01
    num_points: int = 512

    def validate(self) -> None:
        if self.width < 1 or self.height < 1:
            raise ValueError(f"CameraConfig.width/height must be >= 1, got {self.width}x{self.height}")
        if self.num_points < 1:
            raise ValueError(f"CameraConfig.num_points must be >= 1, got {self.num_points}")


class WorldCamera:
    """Points = the world's keypoints and object position, repeated (no rendering)."""

    def __init__(self, world, cfg, seed=0):
        n = world.cfg.world_count
        self.world, self.cfg = world, cfg
        dev = world.model.device
        self.points = wp.zeros((n, cfg.num_points), dtype=wp.vec3, device=dev)
        self.point_label = wp.zeros((n, cfg.num_points), dtype=wp.int32, device=dev)
        self.valid_count = wp.zeros(n, dtype=wp.int32, device=dev)

    def redraw(self, mask) -> None:
        pass

    def capture(self) -> None:
        kp = wp.to_torch(self.world.keypoints)
        obj = wp.to_torch(self.world.object_pose)[:, None, :3]
        src = torch.cat([kp, obj], 1)
        p = wp.to_torch(self.points)
        idx = torch.arange(p.shape[1], device=p.device) % src.shape[1]
        p.copy_(src[:, idx])
        wp.to_torch(self.point_label).fill_(1)
        wp.to_torch(self.valid_count).fill_(p.shape[1])


@dataclass(frozen=True)
class StudentConfig:
    latent_dim: int = 64
    point_feature_dim: int = 256
    hidden_dims: tuple[int, ...] = (1024, 512, 256)
    sa_npoints: tuple[int, ...] = (128, 32)
    sa_radii: tuple[float, ...] = (0.04, 0.08)
    sa_nsample: tuple[int, ...] = (16, 16)


class StudentPolicy(nn.Module):
    def __init__(self, cfg, proprio_dim, priv_dim, goal_dims, action_dim):
        super().__init__()
        self.cfg = cfg
        self.goal_names = list(goal_dims)
        g = sum(goal_dims.values())
        self.tokens = nn.ParameterDict({k: nn.Parameter(torch.zeros(v)) for k, v in goal_dims.items()})
        self.prior = nn.Linear(proprio_dim + 3, 2 * cfg.latent_dim)
        self.enc = nn.Linear(priv_dim, 2 * cfg.latent_dim)
        self.dec = nn.Sequential(nn.Linear(cfg.latent_dim + proprio_dim + 3 + g, 128), nn.ELU(), nn.Linear(128, action_dim))

    def _ctx(self, proprio, points, point_mask, goals, goal_mask):
        m = point_mask.float()[..., None]
        pf = (points * m).sum(1) / m.sum(1).clamp(min=1)
        gs = [torch.where(goal_mask[:, i:i + 1], goals[k], self.tokens[k].expand_as(goals[k]))
              for i, k in enumerate(self.goal_names)]
        return torch.cat([proprio, pf], 1), torch.cat(gs, 1)

    def forward_train(self, proprio, points, point_mask, goals, goal_mask, priv, eps):
        x, g = self._ctx(proprio, points, point_mask, goals, goal_mask)
        mu_p, lv_p = self.prior(x).chunk(2, -1)
        mu_q, lv_q = self.enc(priv).chunk(2, -1)
        z = mu_p + mu_q + torch.exp(0.5 * lv_q) * eps
        kl = 0.5 * (lv_p - lv_q + (lv_q.exp() + mu_q ** 2) / lv_p.exp() - 1).sum(-1)
        return self.dec(torch.cat([z, x, g], 1)), kl

    def act(self, proprio, points, point_mask, goals, goal_mask, eps):
        x, g = self._ctx(proprio, points, point_mask, goals, goal_mask)
        mu_p, lv_p = self.prior(x).chunk(2, -1)
        return self.dec(torch.cat([mu_p + torch.exp(0.5 * lv_p) * eps, x, g], 1))

    def spec(self):
        from dataclasses import asdict
        return {"config": asdict(self.cfg), "proprio_dim": self.prior.in_features - 3, "priv_dim": self.enc.in_features,
                "goal_dims": {k: v.shape[0] for k, v in self.tokens.items()}, "action_dim": self.dec[-1].out_features}

    @classmethod
    def from_spec(cls, spec):
        c = StudentConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in spec["config"].items()})
        return cls(c, spec["proprio_dim"], spec["priv_dim"], dict(spec["goal_dims"]), spec["action_dim"])

    def update_normalizers(self, proprio, priv, goals=None, sync=None):
        pass

    def sample_eps(self, n, generator=None):
        dev = generator.device if generator is not None else "cpu"
        return torch.randn(n, self.cfg.latent_dim, generator=generator, device=dev)


def distill_loss(action, teacher_action, kl, beta):
    rec = ((action - teacher_action) ** 2).sum(-1).mean()
    k = kl.mean()
    return rec + beta * k, {"loss": float(rec + beta * k), "reconstruction": float(rec), "kl": float(k)}


class BetaSchedule:
    def __init__(self, start, end, ramp):
        self.start, self.end, self.ramp = start, end, ramp

    def __call__(self, it):
        return self.start + (self.end - self.start) * min(1.0, it / self.ramp)


def install() -> None:
    for name, attrs in (("dexplore.sim.camera", {"CameraConfig": CameraConfig, "WorldCamera": WorldCamera}),
                        ("dexplore.learn.student", {"StudentConfig": StudentConfig, "StudentPolicy": StudentPolicy}),
                        ("dexplore.learn.distill_loss", {"distill_loss": distill_loss, "BetaSchedule": BetaSchedule})):
        try:
            __import__(name)
        except ImportError:
            mod = types.ModuleType(name)
            mod.__dict__.update(attrs)
            sys.modules[name] = mod
