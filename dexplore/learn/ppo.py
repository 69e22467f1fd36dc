"""The PPO update: clipped surrogate, (clipped) value loss, entropy bonus, bounds loss on the
policy mean, KL-adaptive learning rate of the actor (the critic at its own fixed rate, or on the
actor's), gradient clipping; distributed runs average gradients, KL and return statistics across
ranks."""

from __future__ import annotations

import math

import torch
from torch import nn

from dexplore.learn import distributed
from dexplore.learn.config import PPOConfig
from dexplore.learn.models import ActorCritic
from dexplore.learn.storage import RolloutStorage


def surrogate_loss(log_probs: torch.Tensor, old_log_probs: torch.Tensor, advantages: torch.Tensor,
                   clip_param: float) -> torch.Tensor:
    """PPO's clipped surrogate to minimize: mean(max(-A r, -A clip(r, 1-eps, 1+eps))) with
    r = exp(log_probs - old_log_probs); all inputs (B,)."""
    ratio = torch.exp(log_probs - old_log_probs)
    unclipped = -advantages * ratio
    clipped = -advantages * ratio.clamp(1.0 - clip_param, 1.0 + clip_param)
    return torch.max(unclipped, clipped).mean()


def value_loss(values: torch.Tensor, old_values: torch.Tensor, returns: torch.Tensor, clip_param: float,
               clipped: bool) -> torch.Tensor:
    """Mean squared value error (B,) inputs; with clipped, the pessimistic max of the plain
    error and the error of old_values + clip(values - old_values, +-clip_param)."""
    plain = (returns - values) ** 2
    if not clipped:
        return plain.mean()
    v_clipped = old_values + (values - old_values).clamp(-clip_param, clip_param)
    return torch.max(plain, (returns - v_clipped) ** 2).mean()


def bounds_loss(mean: torch.Tensor, bound: float) -> torch.Tensor:
    """rl_games' ``bound_loss`` on the policy mean (B, A): the batch mean of
    sum_a (max(mean_a - bound, 0)^2 + max(-bound - mean_a, 0)^2). Zero while every |mean_a| <=
    bound; its gradient pulls an out-of-range mean back toward the bound."""
    high = (mean - bound).clamp(min=0.0) ** 2
    low = (-bound - mean).clamp(min=0.0) ** 2
    return (high + low).sum(-1).mean()


def value_clip_range(returns: torch.Tensor, clip_param: float, scale: str) -> float:
    """The value clip's half-width for this update: ``clip_param`` ("absolute", in return units)
    or ``clip_param`` times the root mean square of the rollout's returns (``"return_rms"``, over
    every rank's samples; floored at 1e-8). The RMS, not the std, because a raw critic starts far
    from the returns' mean, and a clip of a fraction of their spread would hold it there.
    returns: any shape."""
    if scale == "absolute":
        return float(clip_param)
    r = returns.detach().reshape(-1).to(torch.float64)
    stats = [torch.stack((torch.full((), float(r.numel()), dtype=torch.float64, device=r.device), (r * r).sum()))]
    distributed.sync_tensors_(stats)  # a no-op in a single process
    n, squares = stats[0].tolist()
    return float(clip_param) * max((squares / max(n, 1.0)) ** 0.5, 1e-8)


def gaussian_kl(mean_old: torch.Tensor, std_old: torch.Tensor, mean_new: torch.Tensor,
                std_new: torch.Tensor) -> torch.Tensor:
    """KL(old || new) of diagonal Gaussians, (B, A) inputs -> (B,) summed over actions."""
    return (torch.log(std_new / std_old) + (std_old**2 + (mean_old - mean_new) ** 2) / (2.0 * std_new**2)
            - 0.5).sum(-1)


def adapt_learning_rate(lr: float, kl: float, desired_kl: float, min_lr: float, max_lr: float) -> float:
    """rsl_rl's rule: kl > 2 desired -> lr / 1.5 (floor min_lr); kl < desired / 2 -> lr * 1.5
    (cap max_lr); else unchanged."""
    if kl > 2.0 * desired_kl:
        return max(min_lr, lr / 1.5)
    if kl < 0.5 * desired_kl:
        return min(max_lr, lr * 1.5)
    return lr


class PPO:
    """Owns the optimizer and the learning rates; update(storage) runs the epochs.

    With ``cfg.critic_learning_rate > 0`` the optimizer has two parameter groups: the actor's
    (its MLP and log-std), whose rate the KL rule moves, and the critic's at that fixed rate, each
    with its own gradient-norm clip (a large value-loss gradient then no longer shrinks the
    actor's step). With 0, one group of all parameters on the actor's rate and one clip."""

    def __init__(self, actor_critic: ActorCritic, cfg: PPOConfig):
        """Under torch.distributed, gradients and the KL are averaged over ranks, so every
        rank takes the same step at the same learning rate and the replicas stay equal."""
        self.actor_critic, self.cfg = actor_critic, cfg
        self.params = [p for p in actor_critic.parameters() if p.requires_grad]
        critic = {id(p) for p in actor_critic.critic.parameters()}
        if cfg.critic_learning_rate > 0:
            self.groups = [[p for p in self.params if id(p) not in critic], [p for p in self.params if id(p) in critic]]
            self.optimizer = torch.optim.Adam([{"params": self.groups[0], "lr": cfg.learning_rate},
                                               {"params": self.groups[1], "lr": cfg.critic_learning_rate}])
        else:
            self.groups = [self.params]
            self.optimizer = torch.optim.Adam(self.params, lr=cfg.learning_rate)
        self.learning_rate = cfg.learning_rate
        """The actor's current rate (every parameter's when the critic shares it)."""
        self._log_std_cap = math.log(cfg.max_noise_std) if cfg.max_noise_std > 0 else None

    @property
    def critic_learning_rate(self) -> float:
        """The critic's current rate (the actor's when they share one group)."""
        return float(self.optimizer.param_groups[-1]["lr"])

    def _set_lr(self, lr: float) -> None:
        """Set the actor's rate (and the critic's when it has no group of its own)."""
        self.learning_rate = lr
        self.optimizer.param_groups[0]["lr"] = lr

    def update(self, storage: RolloutStorage, generator: torch.Generator | None = None) -> dict[str, float]:
        """PPO epochs over storage (returns must be computed). Returns mean losses and rates:
        surrogate_loss, value_loss, bounds_loss, entropy, kl, mean_beyond_bound (share of the
        batch's action means with |mean| > bounds_loss_bound), value_clip_range, learning_rate,
        critic_learning_rate."""
        cfg = self.cfg
        totals = {"surrogate_loss": 0.0, "value_loss": 0.0, "bounds_loss": 0.0, "entropy": 0.0, "kl": 0.0,
                  "mean_beyond_bound": 0.0}
        clip_range = value_clip_range(storage.returns, cfg.clip_param, cfg.value_clip_scale)
        n = 0
        for batch in storage.mini_batches(cfg.num_mini_batches, cfg.num_learning_epochs, generator):
            log_probs, entropy, mean, std = self.actor_critic.evaluate_actions(batch.obs, batch.actions)
            values = self.actor_critic.evaluate(batch.obs)
            with torch.no_grad():
                kl = gaussian_kl(batch.old_mean, batch.old_std, mean, std).mean()
                kl = float(distributed.mean_across_ranks(kl))
            if cfg.schedule == "adaptive":
                self._set_lr(adapt_learning_rate(self.learning_rate, kl, cfg.desired_kl,
                                                 cfg.min_learning_rate, cfg.max_learning_rate))
            surr = surrogate_loss(log_probs, batch.old_log_probs, batch.advantages, cfg.clip_param)
            v_loss = value_loss(values, batch.old_values, batch.returns, clip_range, cfg.use_clipped_value_loss)
            b_loss = bounds_loss(mean, cfg.bounds_loss_bound)
            ent = entropy.mean()
            loss = surr + cfg.value_loss_coef * v_loss - cfg.entropy_coef * ent + cfg.bounds_loss_coef * b_loss
            self.optimizer.zero_grad(set_to_none=False)
            loss.backward()
            distributed.average_gradients_(self.params)
            for group in self.groups:
                nn.utils.clip_grad_norm_(group, cfg.max_grad_norm)
            self.optimizer.step()
            if self._log_std_cap is not None and self.actor_critic.log_std.requires_grad:
                with torch.no_grad():  # a projection, so the std can still fall once it sits at the cap
                    self.actor_critic.log_std.clamp_(max=self._log_std_cap)
            totals["surrogate_loss"] += surr.item()
            totals["value_loss"] += v_loss.item()
            totals["bounds_loss"] += b_loss.item()
            totals["entropy"] += ent.item()
            totals["kl"] += kl
            totals["mean_beyond_bound"] += float((mean.detach().abs() > cfg.bounds_loss_bound).float().mean())
            n += 1
        out = {k: v / max(n, 1) for k, v in totals.items()}
        out["value_clip_range"] = clip_range
        out["learning_rate"] = self.learning_rate
        out["critic_learning_rate"] = self.critic_learning_rate
        return out

    def state_dict(self) -> dict:
        return {"optimizer": self.optimizer.state_dict(), "learning_rate": float(self.learning_rate)}

    def load_state_dict(self, state: dict) -> None:
        """Restore optimizer and rates. The critic's rate comes from the config (a fixed rate).
        An optimizer state with another number of parameter groups (one: the critic shared the
        actor's rate, ``critic_learning_rate = 0``; two: its own rate) raises ValueError naming
        the field."""
        groups = len(state["optimizer"]["param_groups"])
        if groups != len(self.optimizer.param_groups):
            had = "shared the actor's rate (critic_learning_rate = 0)" if groups == 1 else "had its own rate"
            raise ValueError(f"the checkpoint's critic {had}; resume it with the same critic_learning_rate "
                             f"(this run has critic_learning_rate = {self.cfg.critic_learning_rate})")
        self.optimizer.load_state_dict(state["optimizer"])
        self._set_lr(float(state["learning_rate"]))
        if len(self.optimizer.param_groups) == 2:
            self.optimizer.param_groups[1]["lr"] = self.cfg.critic_learning_rate
