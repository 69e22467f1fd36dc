"""Actor-critic MLPs: a Gaussian policy with a state-independent learned log-std, and a
separate value network. Inputs are (already normalized) observations (B, num_obs) float32."""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn

_ACTIVATIONS = {"elu": nn.ELU, "relu": nn.ReLU, "tanh": nn.Tanh}


def mlp(in_dim: int, hidden_dims: Sequence[int], out_dim: int, activation: str, out_gain: float) -> nn.Sequential:
    """Linear-activation stack; orthogonal init (gain sqrt 2), last layer gain out_gain
    (small for the actor so the first actions are near zero mean)."""
    layers: list[nn.Module] = []
    dims = [in_dim, *hidden_dims]
    for a, b in zip(dims[:-1], dims[1:]):
        layers += [nn.Linear(a, b), _ACTIVATIONS[activation]()]
    layers.append(nn.Linear(dims[-1], out_dim))
    for i, layer in enumerate(m for m in layers if isinstance(m, nn.Linear)):
        last = i == len(hidden_dims)
        nn.init.orthogonal_(layer.weight, gain=out_gain if last else math.sqrt(2.0))
        nn.init.zeros_(layer.bias)
    return nn.Sequential(*layers)


class ActorCritic(nn.Module):
    """Separate actor and critic MLPs; actions ~ Normal(actor(obs), exp(log_std))."""

    def __init__(self, num_obs: int, num_actions: int, actor_hidden_dims: Sequence[int] = (1024, 1024, 1024, 512),
                 critic_hidden_dims: Sequence[int] = (1024, 1024, 1024, 512), activation: str = "elu",
                 init_noise_std: float | Sequence[float] = 1.0):
        """``init_noise_std``: one initial std for every action, or one per action."""
        super().__init__()
        self.num_obs, self.num_actions = int(num_obs), int(num_actions)
        self.actor = mlp(num_obs, actor_hidden_dims, num_actions, activation, out_gain=0.01)
        self.critic = mlp(num_obs, critic_hidden_dims, 1, activation, out_gain=1.0)
        if isinstance(init_noise_std, (int, float)):
            std = torch.full((num_actions,), float(init_noise_std))
        else:
            std = torch.tensor([float(x) for x in init_noise_std])
            if std.shape != (num_actions,):
                raise ValueError(f"ActorCritic: init_noise_std has {std.numel()} entries for {num_actions} actions")
        if not bool((std > 0).all()):
            raise ValueError(f"ActorCritic: init_noise_std must be > 0, got {std.tolist()}")
        self.log_std = nn.Parameter(std.log())
        """Log standard deviation per action dimension, shape (num_actions,)."""

    @property
    def action_std(self) -> torch.Tensor:
        """Current action standard deviation, shape (num_actions,)."""
        return self.log_std.exp()

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Normal:
        """The policy at obs (B, num_obs): a diagonal Normal with batch shape (B, num_actions)."""
        mean = self.actor(obs)
        return torch.distributions.Normal(mean, self.action_std.expand_as(mean))

    def act(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Sample actions for obs (B, num_obs). Returns (actions (B, A), log_prob (B,),
        mean (B, A), std (B, A)); actions are unclipped samples."""
        dist = self.distribution(obs)
        actions = dist.sample()
        return actions, dist.log_prob(actions).sum(-1), dist.mean, dist.stddev

    def evaluate(self, obs: torch.Tensor) -> torch.Tensor:
        """State value V(obs), shape (B,)."""
        return self.critic(obs).squeeze(-1)

    def evaluate_actions(self, obs: torch.Tensor, actions: torch.Tensor
                         ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """For the PPO update: (log_prob (B,), entropy (B,), mean (B, A), std (B, A)) of
        actions (B, A) under the current policy at obs (B, num_obs)."""
        dist = self.distribution(obs)
        return dist.log_prob(actions).sum(-1), dist.entropy().sum(-1), dist.mean, dist.stddev

    def act_inference(self, obs: torch.Tensor) -> torch.Tensor:
        """Deterministic action: the policy mean (B, A) (not clipped)."""
        return self.actor(obs)


class InferencePolicy(nn.Module):
    """Raw observation (B, num_obs) -> deterministic action in [-1, 1] (B, A): normalizer,
    actor mean, clip. For evaluation, export (torch.jit / onnx) and deployment."""

    def __init__(self, normalizer: nn.Module, actor_critic: ActorCritic):
        super().__init__()
        self.normalizer = normalizer
        self.actor = actor_critic.actor

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.actor(self.normalizer(obs)).clamp(-1.0, 1.0)
