"""The PPO update: clipped surrogate, (clipped) value loss, entropy bonus, KL-adaptive
learning rate, gradient clipping; distributed runs average gradients and KL across ranks."""

from __future__ import annotations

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
    """Owns the optimizer and the learning rate; update(storage) runs the epochs."""

    def __init__(self, actor_critic: ActorCritic, cfg: PPOConfig):
        """Under torch.distributed, gradients and the KL are averaged over ranks, so every
        rank takes the same step at the same learning rate and the replicas stay equal."""
        self.actor_critic, self.cfg = actor_critic, cfg
        self.params = [p for p in actor_critic.parameters() if p.requires_grad]
        self.optimizer = torch.optim.Adam(self.params, lr=cfg.learning_rate)
        self.learning_rate = cfg.learning_rate

    def _set_lr(self, lr: float) -> None:
        self.learning_rate = lr
        for group in self.optimizer.param_groups:
            group["lr"] = lr

    def update(self, storage: RolloutStorage, generator: torch.Generator | None = None) -> dict[str, float]:
        """PPO epochs over storage (returns must be computed). Returns mean losses:
        surrogate_loss, value_loss, entropy, kl, learning_rate."""
        cfg = self.cfg
        totals = {"surrogate_loss": 0.0, "value_loss": 0.0, "entropy": 0.0, "kl": 0.0}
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
            v_loss = value_loss(values, batch.old_values, batch.returns, cfg.clip_param, cfg.use_clipped_value_loss)
            ent = entropy.mean()
            loss = surr + cfg.value_loss_coef * v_loss - cfg.entropy_coef * ent
            self.optimizer.zero_grad(set_to_none=False)
            loss.backward()
            distributed.average_gradients_(self.params)
            nn.utils.clip_grad_norm_(self.params, cfg.max_grad_norm)
            self.optimizer.step()
            totals["surrogate_loss"] += surr.item()
            totals["value_loss"] += v_loss.item()
            totals["entropy"] += ent.item()
            totals["kl"] += kl
            n += 1
        out = {k: v / max(n, 1) for k, v in totals.items()}
        out["learning_rate"] = self.learning_rate
        return out

    def state_dict(self) -> dict:
        return {"optimizer": self.optimizer.state_dict(), "learning_rate": float(self.learning_rate)}

    def load_state_dict(self, state: dict) -> None:
        self.optimizer.load_state_dict(state["optimizer"])
        self._set_lr(float(state["learning_rate"]))
