"""Rollout storage: (T, N, ...) buffers allocated once, GAE returns, mini-batches."""

from __future__ import annotations

from collections.abc import Iterator
from typing import NamedTuple

import torch


class MiniBatch(NamedTuple):
    """One PPO mini-batch, B samples flattened from (T, N)."""

    obs: torch.Tensor  # (B, num_obs) normalized observations
    actions: torch.Tensor  # (B, A) unclipped sampled actions
    old_log_probs: torch.Tensor  # (B,)
    old_values: torch.Tensor  # (B,)
    old_mean: torch.Tensor  # (B, A)
    old_std: torch.Tensor  # (B, A)
    returns: torch.Tensor  # (B,)
    advantages: torch.Tensor  # (B,) normalized over the rollout


def bootstrap_time_outs(rewards: torch.Tensor, values: torch.Tensor, time_outs: torch.Tensor,
                        gamma: float) -> torch.Tensor:
    """rsl_rl's time-out bootstrap: an episode cut by the time limit (not by failure) should
    not look terminal, so add gamma * V(s_t) to its last reward. All (N,); returns a new
    tensor. V(s_t) stands in for V(s_{t+1}), which the auto-reset has already replaced."""
    return rewards + gamma * values * time_outs.to(rewards.dtype)


def compute_gae(rewards: torch.Tensor, values: torch.Tensor, dones: torch.Tensor, last_values: torch.Tensor,
                gamma: float, lam: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalized advantage estimation. rewards, values, dones: (T, N) float (dones 1 where
    the step ended an episode, time-outs included); last_values: (N,) V of the state after
    the last step. Returns (advantages (T, N), returns (T, N) = advantages + values)."""
    num_steps = rewards.shape[0]
    advantages = torch.empty_like(rewards)
    next_adv = torch.zeros_like(last_values)
    next_values = last_values
    for t in reversed(range(num_steps)):
        not_done = 1.0 - dones[t]
        delta = rewards[t] + gamma * next_values * not_done - values[t]
        next_adv = delta + gamma * lam * not_done * next_adv
        advantages[t] = next_adv
        next_values = values[t]
    return advantages, advantages + values


class RolloutStorage:
    """Per-iteration rollout buffers, shape (num_steps, num_envs, ...), float32 on device."""

    def __init__(self, num_steps: int, num_envs: int, num_obs: int, num_actions: int, device: str | torch.device):
        self.num_steps, self.num_envs = num_steps, num_envs
        z = lambda *shape: torch.zeros(num_steps, num_envs, *shape, device=device)  # noqa: E731
        self.obs, self.actions = z(num_obs), z(num_actions)
        self.log_probs, self.values, self.rewards, self.dones = z(), z(), z(), z()
        self.mean, self.std = z(num_actions), z(num_actions)
        self.advantages, self.returns = z(), z()

    def add(self, t: int, obs, actions, log_probs, values, mean, std, rewards, dones) -> None:
        """Copy step t's tensors in (obs (N, O), actions/mean/std (N, A), the rest (N,));
        copies, because the env overwrites its obs/reward views every step."""
        self.obs[t].copy_(obs)
        self.actions[t].copy_(actions)
        self.log_probs[t].copy_(log_probs)
        self.values[t].copy_(values)
        self.mean[t].copy_(mean)
        self.std[t].copy_(std)
        self.rewards[t].copy_(rewards)
        self.dones[t].copy_(dones)

    def compute_returns(self, last_values: torch.Tensor, gamma: float, lam: float) -> None:
        """Fill advantages (normalized to zero mean, unit std over the rollout) and returns."""
        adv, self.returns[:] = compute_gae(self.rewards, self.values, self.dones, last_values, gamma, lam)
        self.advantages[:] = (adv - adv.mean()) / (adv.std() + 1e-8)

    def mini_batches(self, num_mini_batches: int, num_epochs: int,
                     generator: torch.Generator | None = None) -> Iterator[MiniBatch]:
        """num_epochs passes, each a fresh random permutation split into num_mini_batches."""
        total = self.num_steps * self.num_envs
        size = total // num_mini_batches
        flat = [x.flatten(0, 1) for x in (self.obs, self.actions, self.log_probs, self.values,
                                          self.mean, self.std, self.returns, self.advantages)]
        device = self.obs.device
        for _ in range(num_epochs):
            perm = torch.randperm(total, generator=generator, device="cpu").to(device)
            for i in range(num_mini_batches):
                idx = perm[i * size:(i + 1) * size]
                yield MiniBatch(*(x[idx] for x in flat))
