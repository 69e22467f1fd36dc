"""The vision student: a latent-variable policy distilled from the state teacher.

Three networks share one PointNet++ encoder of the point cloud:
- prior p(z | proprio, points) = N(mu_p, diag exp logvar_p),
- encoder q(z | priv) = N(mu_q, diag exp logvar_q), priv being the teacher's observation
  (privileged state and reference), used in training only,
- decoder pi(a | z, proprio, point feature, goals).
In training z = mu_p + mu_q + exp(0.5 logvar_q) eps, with KL(N(mu_p + mu_q, Sigma_q) || N(mu_p, Sigma_p));
at inference (``act``) the encoder is dropped and z = mu_p + exp(0.5 logvar_p) eps. eps (B, latent_dim)
comes from the caller, who holds it fixed for an episode.

Sparse goals, MaskedMimic style: goal group i is given where goal_mask[:, i] is True and replaced
by that group's learned mask token where False (its values then never reach the output); the mask
bits go to the decoder too.

Inputs are raw: proprio, priv and each goal group pass through the model's own running
normalizers (EmpiricalNormalizer, statistics in the state_dict). The model never updates them in
a forward; the trainer calls ``update_normalizers`` on collected batches. Points are metres and
not normalized. Actions are the teacher's action space, unclipped (the env clips to [-1, 1])."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields

import torch
from torch import nn

from dexplore.learn.distill_loss import gaussian_kl
from dexplore.learn.models import _ACTIVATIONS, mlp
from dexplore.learn.normalizer import EmpiricalNormalizer, SyncFn
from dexplore.learn.pointnet import PointNetEncoder


@dataclass(frozen=True)
class StudentConfig:
    """Sizes of the student's networks. Field defaults: a 64-d latent, a 256-d point feature,
    (1024, 512, 256) hidden layers for the prior, encoder and decoder each."""

    latent_dim: int = 64
    """Size of z."""
    point_feature_dim: int = 256
    """Size of the PointNet++ global feature given to the prior and the decoder."""
    hidden_dims: tuple[int, ...] = (1024, 512, 256)
    """Hidden widths of each of the prior, encoder and decoder MLPs."""
    sa_npoints: tuple[int, ...] = (128, 32)
    """Centroids per PointNet++ set-abstraction layer (farthest-point sampled)."""
    sa_radii: tuple[float, ...] = (0.04, 0.08)
    """Ball-query radius per set-abstraction layer, m."""
    sa_nsample: tuple[int, ...] = (16, 16)
    """Neighbours per ball per set-abstraction layer."""
    sa_mlps: tuple[tuple[int, ...], ...] = ((32, 32, 64), (64, 64, 128))
    """Shared-MLP widths per set-abstraction layer."""
    global_mlp: tuple[int, ...] = (128, 256)
    """Widths of the global PointNet layer before its max pool."""
    point_channels: int = 0
    """Per-point features beside xyz (e.g. a one-hot object/hand label); 0: xyz only."""
    activation: str = "elu"
    """Activation of the prior, encoder and decoder MLPs (elu, relu or tanh)."""
    normalize_obs: bool = True
    """Normalize proprio, priv and goals with running statistics (False: identity)."""
    obs_clip: float = 10.0
    """Clip of the normalized inputs, in standard deviations."""
    logvar_min: float = -10.0
    """Lower clamp of the prior's and encoder's log-variances."""
    logvar_max: float = 2.0
    """Upper clamp of the prior's and encoder's log-variances."""

    def validate(self) -> None:
        """Raises ValueError naming the first bad field."""
        positive = {"latent_dim": self.latent_dim, "point_feature_dim": self.point_feature_dim}
        for name, v in positive.items():
            if v < 1:
                raise ValueError(f"StudentConfig.{name} must be >= 1, got {v}")
        for name in ("hidden_dims", "global_mlp"):
            widths = getattr(self, name)
            if not widths or min(widths) < 1:
                raise ValueError(f"StudentConfig.{name} must be a non-empty tuple of widths >= 1, got {widths}")
        n = len(self.sa_npoints)
        if n == 0 or not (len(self.sa_radii) == len(self.sa_nsample) == len(self.sa_mlps) == n):
            raise ValueError(f"StudentConfig: sa_npoints, sa_radii, sa_nsample and sa_mlps must be as many and "
                             f"at least one, got {len(self.sa_npoints)}, {len(self.sa_radii)}, "
                             f"{len(self.sa_nsample)}, {len(self.sa_mlps)}")
        if min(self.sa_npoints) < 1 or min(self.sa_nsample) < 1:
            raise ValueError(f"StudentConfig.sa_npoints and sa_nsample must be >= 1, got {self.sa_npoints}, "
                             f"{self.sa_nsample}")
        if min(self.sa_radii) <= 0:
            raise ValueError(f"StudentConfig.sa_radii must be > 0 m, got {self.sa_radii}")
        if any(not w or min(w) < 1 for w in self.sa_mlps):
            raise ValueError(f"StudentConfig.sa_mlps must hold non-empty width tuples >= 1, got {self.sa_mlps}")
        if self.point_channels < 0:
            raise ValueError(f"StudentConfig.point_channels must be >= 0, got {self.point_channels}")
        if self.activation not in _ACTIVATIONS:
            raise ValueError(f"StudentConfig.activation must be one of {sorted(_ACTIVATIONS)}, got {self.activation!r}")
        if self.obs_clip <= 0:
            raise ValueError(f"StudentConfig.obs_clip must be > 0, got {self.obs_clip}")
        if not self.logvar_min < self.logvar_max:
            raise ValueError(f"StudentConfig: need logvar_min < logvar_max, got {self.logvar_min}, {self.logvar_max}")

    @classmethod
    def from_dict(cls, d: Mapping) -> StudentConfig:
        """The config from asdict() output (lists accepted for tuples); ValueError on unknown fields."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"StudentConfig: unknown fields {unknown}")
        tupled = {k: tuple(tuple(w) for w in v) if k == "sa_mlps" else tuple(v) if isinstance(v, list | tuple) else v
                  for k, v in d.items()}
        return cls(**tupled)


class StudentPolicy(nn.Module):
    """The student (see the module docstring). Shapes: proprio (B, proprio_dim), points (B, N, 3) m,
    point_mask (B, N) bool (False: empty slot, never read), goals {name: (B, goal_dims[name])},
    goal_mask (B, len(goal_dims)) bool in goal_dims' order (True: given), priv (B, priv_dim),
    eps (B, latent_dim), point_features (B, N, point_channels) or None."""

    def __init__(self, cfg: StudentConfig, proprio_dim: int, priv_dim: int, goal_dims: dict[str, int],
                 action_dim: int):
        super().__init__()
        cfg.validate()
        for name, d in goal_dims.items():
            if not name.isidentifier() or int(d) < 1:
                raise ValueError(f"StudentPolicy: goal {name!r} needs an identifier name and a size >= 1, got {d}")
        if min(proprio_dim, priv_dim, action_dim) < 1:
            raise ValueError(f"StudentPolicy: proprio_dim, priv_dim and action_dim must be >= 1, got "
                             f"{proprio_dim}, {priv_dim}, {action_dim}")
        self.cfg = cfg
        self.proprio_dim, self.priv_dim, self.action_dim = int(proprio_dim), int(priv_dim), int(action_dim)
        self.goal_dims = {k: int(v) for k, v in goal_dims.items()}
        self.goal_names = tuple(self.goal_dims)
        """Goal groups in goal_mask's column order."""
        norm = dict(clip=cfg.obs_clip, enabled=cfg.normalize_obs)
        self.proprio_norm = EmpiricalNormalizer(self.proprio_dim, **norm)
        self.priv_norm = EmpiricalNormalizer(self.priv_dim, **norm)
        self.goal_norms = nn.ModuleDict({k: EmpiricalNormalizer(d, **norm) for k, d in self.goal_dims.items()})
        self.goal_tokens = nn.ParameterDict({k: nn.Parameter(torch.zeros(d)) for k, d in self.goal_dims.items()})
        """Learned mask token per goal group, in normalized units, shape (goal_dims[name],)."""
        self.points = PointNetEncoder(cfg.point_feature_dim, cfg.sa_npoints, cfg.sa_radii, cfg.sa_nsample, cfg.sa_mlps,
                                      cfg.global_mlp, cfg.point_channels)
        latent2 = 2 * cfg.latent_dim
        goal_in = sum(self.goal_dims.values()) + len(self.goal_dims)
        self.prior = mlp(self.proprio_dim + cfg.point_feature_dim, cfg.hidden_dims, latent2, cfg.activation, 0.01)
        self.encoder = mlp(self.priv_dim, cfg.hidden_dims, latent2, cfg.activation, 0.01)
        self.decoder = mlp(cfg.latent_dim + self.proprio_dim + cfg.point_feature_dim + goal_in, cfg.hidden_dims,
                           self.action_dim, cfg.activation, 0.01)

    # -- construction from a checkpoint --------------------------------------------------------
    def spec(self) -> dict:
        """Everything the constructor needs, as primitives (for a weights_only checkpoint)."""
        return {"config": asdict(self.cfg), "proprio_dim": self.proprio_dim, "priv_dim": self.priv_dim,
                "goal_dims": dict(self.goal_dims), "action_dim": self.action_dim}

    @classmethod
    def from_spec(cls, spec: Mapping) -> StudentPolicy:
        """A fresh (untrained) model built from spec(); load its state_dict after."""
        return cls(StudentConfig.from_dict(spec["config"]), spec["proprio_dim"], spec["priv_dim"],
                   dict(spec["goal_dims"]), spec["action_dim"])

    # -- pieces ----------------------------------------------------------------------------------
    def _check(self, proprio, points, point_mask, goals, goal_mask, eps) -> None:
        b = proprio.shape[0]
        want = {"proprio": (proprio, (b, self.proprio_dim)), "goal_mask": (goal_mask, (b, len(self.goal_names))),
                "eps": (eps, (b, self.cfg.latent_dim)), "point_mask": (point_mask, (b, points.shape[1]))}
        for name, (t, shape) in want.items():
            if tuple(t.shape) != shape:
                raise ValueError(f"StudentPolicy: {name} must be {shape}, got {tuple(t.shape)}")
        if points.ndim != 3 or points.shape[0] != b or points.shape[2] != 3:
            raise ValueError(f"StudentPolicy: points must be ({b}, N, 3), got {tuple(points.shape)}")
        if set(goals) != set(self.goal_names):
            raise ValueError(f"StudentPolicy: goals must be {list(self.goal_names)}, got {sorted(goals)}")
        for name, d in self.goal_dims.items():
            if tuple(goals[name].shape) != (b, d):
                raise ValueError(f"StudentPolicy: goal {name!r} must be {(b, d)}, got {tuple(goals[name].shape)}")

    def _split(self, out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mu, logvar = out.chunk(2, dim=-1)
        return mu, logvar.clamp(self.cfg.logvar_min, self.cfg.logvar_max)

    def goal_input(self, goals: Mapping[str, torch.Tensor], goal_mask: torch.Tensor) -> torch.Tensor:
        """The decoder's goal input (B, sum goal_dims + len(goal_dims)): each group normalized
        where given, its mask token where not, then the mask bits as 0/1."""
        mask = goal_mask.bool()
        dtype = next(iter(goals.values())).dtype if goals else torch.float32
        parts = []
        for i, name in enumerate(self.goal_names):
            g = self.goal_norms[name](goals[name])
            parts.append(torch.where(mask[:, i:i + 1], g, self.goal_tokens[name].to(g.dtype).expand_as(g)))
        parts.append(mask.to(dtype))
        return torch.cat(parts, -1)

    def observe(self, proprio: torch.Tensor, points: torch.Tensor, point_mask: torch.Tensor,
                point_features: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """(normalized proprio (B, proprio_dim), point feature (B, point_feature_dim))."""
        return self.proprio_norm(proprio), self.points(points, point_mask.bool(), point_features)

    def prior_dist(self, proprio_n: torch.Tensor, point_feat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mu_p, logvar_p), each (B, latent_dim), from observe()'s outputs."""
        return self._split(self.prior(torch.cat([proprio_n, point_feat], -1)))

    def encoder_dist(self, priv: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mu_q, logvar_q), each (B, latent_dim), from the raw teacher observation priv (B, priv_dim)."""
        if tuple(priv.shape) != (priv.shape[0], self.priv_dim):
            raise ValueError(f"StudentPolicy: priv must be (B, {self.priv_dim}), got {tuple(priv.shape)}")
        return self._split(self.encoder(self.priv_norm(priv)))

    def decode(self, z: torch.Tensor, proprio_n: torch.Tensor, point_feat: torch.Tensor,
               goal_in: torch.Tensor) -> torch.Tensor:
        """Action (B, action_dim) from z (B, latent_dim), observe()'s outputs and goal_input()."""
        return self.decoder(torch.cat([z, proprio_n, point_feat, goal_in], -1))

    # -- the contract --------------------------------------------------------------------------
    def forward_train(self, proprio: torch.Tensor, points: torch.Tensor, point_mask: torch.Tensor,
                      goals: Mapping[str, torch.Tensor], goal_mask: torch.Tensor, priv: torch.Tensor,
                      eps: torch.Tensor, point_features: torch.Tensor | None = None
                      ) -> tuple[torch.Tensor, torch.Tensor]:
        """Training pass through the encoder: (action (B, action_dim), kl (B,) nats), with
        z = mu_p + mu_q + exp(0.5 logvar_q) eps and kl = KL(N(mu_p + mu_q, Sigma_q) || N(mu_p, Sigma_p))."""
        self._check(proprio, points, point_mask, goals, goal_mask, eps)
        proprio_n, point_feat = self.observe(proprio, points, point_mask, point_features)
        mu_p, logvar_p = self.prior_dist(proprio_n, point_feat)
        mu_q, logvar_q = self.encoder_dist(priv)
        z = mu_p + mu_q + (0.5 * logvar_q).exp() * eps
        action = self.decode(z, proprio_n, point_feat, self.goal_input(goals, goal_mask))
        # mu_q is the offset of q's mean from p's, so (mu_p + mu_q) - mu_p is passed exactly as mu_q
        kl = gaussian_kl(mu_q, logvar_q, torch.zeros_like(mu_q), logvar_p)
        return action, kl

    def act(self, proprio: torch.Tensor, points: torch.Tensor, point_mask: torch.Tensor,
            goals: Mapping[str, torch.Tensor], goal_mask: torch.Tensor, eps: torch.Tensor,
            point_features: torch.Tensor | None = None) -> torch.Tensor:
        """Deployed action (B, action_dim) from the prior alone: z = mu_p + exp(0.5 logvar_p) eps
        (eps = 0: the prior mean). The encoder is not run. Unclipped."""
        self._check(proprio, points, point_mask, goals, goal_mask, eps)
        proprio_n, point_feat = self.observe(proprio, points, point_mask, point_features)
        mu_p, logvar_p = self.prior_dist(proprio_n, point_feat)
        z = mu_p + (0.5 * logvar_p).exp() * eps
        return self.decode(z, proprio_n, point_feat, self.goal_input(goals, goal_mask))

    def sample_eps(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """Standard normal eps (n, latent_dim) on the model's device, drawn on the generator's
        device (the global CPU generator when None)."""
        device = next(self.parameters()).device
        gen_device = generator.device if generator is not None else torch.device("cpu")
        return torch.randn(n, self.cfg.latent_dim, generator=generator, device=gen_device).to(device)

    @torch.no_grad()
    def update_normalizers(self, proprio: torch.Tensor, priv: torch.Tensor,
                           goals: Mapping[str, torch.Tensor] | None = None, sync: SyncFn | None = None) -> None:
        """Fold a batch of raw inputs into the running statistics (no-op when normalize_obs is
        False). goals: every group's true values in every row (the reference), masked or not;
        None leaves the goal statistics as they are. sync: see EmpiricalNormalizer.update."""
        self.proprio_norm.update(proprio, sync)
        self.priv_norm.update(priv, sync)
        for name, g in (goals or {}).items():
            self.goal_norms[name].update(g, sync)
