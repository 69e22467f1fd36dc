"""Running mean/variance of observations (Chan et al.'s parallel Welford update), mergeable
across ranks with the same formula."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from torch import nn

SyncFn = Callable[[Sequence[torch.Tensor]], None]
"""Sum-reduce a list of tensors in place across ranks (dexplore.learn.distributed.sync_tensors_)."""


class EmpiricalNormalizer(nn.Module):
    """y = (x - mean) / sqrt(var + eps), clipped to +-clip (``clip=None``: not clipped); stats in
    float64 buffers so long runs (1e10 samples) keep their precision. Buffers: count (), mean (D,), m2 (D,), where
    m2 is the sum of squared deviations from the mean. Before any sample: mean 0, var 1."""

    def __init__(self, num_features: int, eps: float = 1e-8, clip: float | None = 10.0, enabled: bool = True):
        super().__init__()
        self.num_features, self.eps, self.clip, self.enabled = int(num_features), eps, clip, enabled
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(num_features, dtype=torch.float64))
        self.register_buffer("m2", torch.zeros(num_features, dtype=torch.float64))

    @property
    def var(self) -> torch.Tensor:
        """Population variance (D,) float64 (ones before any sample)."""
        # Branch-free (no host sync per step on CUDA).
        return torch.where(self.count > 0, self.m2 / self.count.clamp(min=1.0), torch.ones_like(self.m2))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Normalize x (B, D) float32 -> (B, D) float32 (a new tensor, never a view of x)."""
        if not self.enabled:
            return x.clone()
        mean, std = self.mean.to(x.dtype), (self.var + self.eps).sqrt().to(x.dtype)
        y = (x - mean) / std
        return y if self.clip is None else y.clamp(-self.clip, self.clip)

    def denormalize(self, y: torch.Tensor) -> torch.Tensor:
        """The inverse of forward (without its clip): y (B, D) -> y * sqrt(var + eps) + mean,
        a new tensor (y itself when disabled is cloned)."""
        if not self.enabled:
            return y.clone()
        return y * (self.var + self.eps).sqrt().to(y.dtype) + self.mean.to(y.dtype)

    @torch.no_grad()
    def update(self, x: torch.Tensor, sync: SyncFn | None = None) -> None:
        """Fold the batch x (B, D) into the stats. With sync (distributed), the batch stats of
        all ranks are merged first, so every rank adds the same global batch and the stats
        stay identical across ranks."""
        if not self.enabled:
            return
        x = x.detach().to(torch.float64)
        n_b = torch.full((), float(x.shape[0]), dtype=torch.float64, device=x.device)  # a fill, not an H2D copy
        mean_b = x.mean(0) if x.shape[0] else torch.zeros_like(self.mean)
        if sync is None:
            m2_b = ((x - mean_b) ** 2).sum(0)
        else:
            # Two reductions: sum n_i and n_i mean_i give the global mean; then sum
            # m2_i + n_i (mean_i - mean)^2 gives the global m2 without cancellation.
            weighted = [n_b, n_b * mean_b]
            sync(weighted)
            n_b = weighted[0]
            mean_b = weighted[1] / n_b.clamp(min=1.0)
            m2_b = [((x - mean_b) ** 2).sum(0)]
            sync(m2_b)
            m2_b = m2_b[0]
        self.merge_(n_b, mean_b, m2_b)

    @torch.no_grad()
    def merge_(self, count_b: torch.Tensor, mean_b: torch.Tensor, m2_b: torch.Tensor) -> None:
        """Merge stats (count_b (), mean_b (D,), m2_b (D,)) of another sample set into these."""
        n_a = self.count.clone()
        n = n_a + count_b
        safe_n = n.clamp(min=1.0)  # n == 0 only when count_b == 0: then both updates are 0
        delta = mean_b.to(self.mean) - self.mean
        self.mean += delta * (count_b / safe_n)
        self.m2 += m2_b.to(self.m2) + delta**2 * (n_a * count_b / safe_n)
        self.count.copy_(n)
