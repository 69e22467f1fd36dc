"""Host side of the sim-to-real options (`EnvConfig.obs_noise`, `EnvConfig.action_latency`):
the per-column noise std of the observation row and each world's action latency."""

from __future__ import annotations

import numpy as np

from .config import EnvConfigError

__all__ = ["obs_noise_std", "draw_latency"]


def obs_noise_std(layout: list[tuple[str, int, int]], items) -> np.ndarray:
    """(O,) float32 std per observation column from ``BLOCK=STD`` items (see EnvConfig.obs_noise);
    a goal block's bare name covers every horizon. An unknown block raises EnvConfigError."""
    std = np.zeros(layout[-1][1] + layout[-1][2], np.float32)
    for item in items:
        name, _, value = str(item).partition("=")
        hits = [(s, k) for n, s, k in layout if n == name or n.split("/", 1)[-1] == name and "/" in n]
        if not hits:
            known = sorted({n.split("/", 1)[-1] for n, _, _ in layout})
            raise EnvConfigError(f"EnvConfig: obs_noise {item!r}: no observation block {name!r} (blocks: {', '.join(known)})")
        for s, k in hits:
            std[s:s + k] = float(value)
    return std


def draw_latency(world_count: int, most: int, seed: int) -> np.ndarray:
    """(N,) int32 latency [control steps] of each world, uniform in 0..most, from (seed, its own
    stream), so turning it on changes no other draw."""
    if most == 0:
        return np.zeros(world_count, np.int32)
    return np.random.default_rng([seed, 0x1A7E]).integers(0, most + 1, size=world_count).astype(np.int32)
