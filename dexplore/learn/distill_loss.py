"""The distillation objective: L = ||a_student - a_teacher||^2 + beta KL(q || p), the closed-form
KL between diagonal Gaussians, and the schedule that raises beta over training."""

from __future__ import annotations

from dataclasses import dataclass

import torch


def gaussian_kl(mu_q: torch.Tensor, logvar_q: torch.Tensor, mu_p: torch.Tensor, logvar_p: torch.Tensor) -> torch.Tensor:
    """KL(N(mu_q, diag exp logvar_q) || N(mu_p, diag exp logvar_p)) in nats, summed over the last
    axis: inputs (B, D) -> (B,).
    Per dimension 0.5 (logvar_p - logvar_q + (exp logvar_q + (mu_q - mu_p)^2) / exp logvar_p - 1)."""
    return 0.5 * (logvar_p - logvar_q + (logvar_q.exp() + (mu_q - mu_p) ** 2) * (-logvar_p).exp() - 1.0).sum(-1)


def distill_loss(action: torch.Tensor, teacher_action: torch.Tensor, kl: torch.Tensor, beta: float
                 ) -> tuple[torch.Tensor, dict[str, float]]:
    """action, teacher_action (B, A); kl (B,); beta >= 0. The reconstruction term is the squared
    Euclidean norm over the action axis, both terms averaged over the batch:
    loss = mean_B ||a - a_teacher||^2 + beta mean_B kl.
    Returns (loss (), {"loss", "reconstruction", "kl", "beta"} as floats, read in one host sync)."""
    if action.shape != teacher_action.shape or kl.shape != action.shape[:1]:
        raise ValueError(f"distill_loss: action {tuple(action.shape)}, teacher_action {tuple(teacher_action.shape)} "
                         f"and kl {tuple(kl.shape)} must be (B, A), (B, A) and (B,)")
    rec = ((action - teacher_action) ** 2).sum(-1).mean()
    kl_mean = kl.mean()
    loss = rec + beta * kl_mean
    values = torch.stack([loss, rec, kl_mean]).detach().tolist()
    return loss, {"loss": values[0], "reconstruction": values[1], "kl": values[2], "beta": float(beta)}


@dataclass(frozen=True)
class BetaSchedule:
    """beta(iteration): ``start`` until ``warmup`` iterations, then linear up to ``end`` over
    ``ramp`` iterations, ``end`` after. Iterations are learner updates, counted from 0."""

    start: float = 1e-4
    """KL weight at the start of training."""
    end: float = 1e-2
    """KL weight once the ramp is over (>= start)."""
    ramp: int = 1000
    """Iterations from start to end (0: a step)."""
    warmup: int = 0
    """Iterations held at start before the ramp."""

    def validate(self) -> None:
        """Raises ValueError naming the first bad field."""
        if not 0.0 <= self.start <= self.end:
            raise ValueError(f"BetaSchedule: need 0 <= start <= end, got start={self.start}, end={self.end}")
        if self.ramp < 0 or self.warmup < 0:
            raise ValueError(f"BetaSchedule: ramp and warmup must be >= 0, got ramp={self.ramp}, warmup={self.warmup}")

    def __call__(self, iteration: int) -> float:
        t = iteration - self.warmup
        if t < 0:
            return float(self.start)
        if t >= self.ramp:
            return float(self.end)
        return float(self.start + (self.end - self.start) * t / self.ramp)
