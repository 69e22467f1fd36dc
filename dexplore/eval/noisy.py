"""Evaluation with the training noise: what the action noise PPO samples during training costs.

The policy plays the actor's raw mean plus Gaussian noise of a chosen per-channel std, as PPO
samples its actions (``Normal(actor(obs), std)``, the env clamping the sum to [-1, 1]; a channel
whose raw mean lies beyond +-1 thus stays at the limit whatever the noise), on every sequence from
frame 0 with evaluation's judging (:func:`dexplore.eval.rollout.evaluate`). Std 0 is the
deterministic evaluation.
"""

from __future__ import annotations

from pathlib import Path

import torch

from .metrics import SuccessCriteria
from .report_files import write_report
from .rollout import evaluate

__all__ = ["CHANNELS", "SampledPolicy", "evaluate_noisy", "format_noisy", "noise_std", "write_noisy"]

WRIST_CHANNELS = 6
"""The first action channels drive the wrist (3 position, 3 rotation); the rest the fingers."""

CHANNELS = ("all", "wrist", "fingers")
"""Which action channels get noise."""


def noise_std(scale: float, num_actions: int, learned_std=None, channels: str = "all") -> torch.Tensor:
    """Per-channel std (num_actions,): ``scale`` times ``learned_std`` (the policy's own std,
    training's noise at scale 1) or, when None, ``scale`` on every channel; zero on the channels
    ``channels`` leaves out ("wrist": the first 6 only, "fingers": the others only)."""
    if scale < 0:
        raise ValueError(f"noise std must be >= 0, got {scale}")
    if channels not in CHANNELS:
        raise ValueError(f"noise channels must be one of {CHANNELS}, got {channels!r}")
    base = torch.ones(num_actions) if learned_std is None else torch.as_tensor(learned_std, dtype=torch.float32).clone()
    if base.shape != (num_actions,):
        raise ValueError(f"learned std has shape {tuple(base.shape)}, the policy has {num_actions} actions")
    std = scale * base
    if channels == "wrist":
        std[WRIST_CHANNELS:] = 0.0
    elif channels == "fingers":
        std[:WRIST_CHANNELS] = 0.0
    return std


class SampledPolicy:
    """Raw obs (B, num_obs) -> actor mean + ``std`` * N(0, 1) (B, A), unclamped, as PPO samples.

    ``inference``: a :class:`dexplore.learn.InferencePolicy` (its ``normalizer`` and ``actor``);
    ``std``: (A,); the noise is drawn from a generator seeded with ``seed``. ``last_mean`` holds
    the raw mean of the last call."""

    def __init__(self, inference, std: torch.Tensor, seed: int = 0):
        self.inference, self.std, self.seed = inference, torch.as_tensor(std, dtype=torch.float32), seed
        self._gen: torch.Generator | None = None
        self.last_mean: torch.Tensor | None = None

    @torch.no_grad()
    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        mu = self.last_mean = self.inference.actor(self.inference.normalizer(obs))
        if self._gen is None:
            self._gen = torch.Generator(device=mu.device).manual_seed(self.seed)
            self.std = self.std.to(mu.device)
        return mu + self.std * torch.randn(mu.shape, generator=self._gen, device=mu.device, dtype=mu.dtype)


def evaluate_noisy(inference, scales, hand, corpus, env_cfg, sim_cfg, *, learned_std=None, channels: str = "all",
                   criteria: SuccessCriteria = SuccessCriteria(), repeats: int = 1, perturb: float = 0.0,
                   seed: int = 0) -> dict:
    """One evaluation per std scale in ``scales`` (see :func:`noise_std`; ``repeats`` / ``perturb``
    / ``seed`` as :func:`dexplore.eval.rollout.evaluate`, the noise seeded with ``seed`` too).
    Returns ``{"channels", "learned_std", "results": {str(scale): {"std": per-channel list,
    **the overall row}}, "sequences": {str(scale): per-rollout rows}}``."""
    num_actions = [m for m in inference.actor.modules() if isinstance(m, torch.nn.Linear)][-1].out_features
    out = {"channels": channels, "learned_std": None if learned_std is None else [float(x) for x in learned_std],
           "repeats": repeats, "perturb_m": perturb, "seed": seed, "results": {}, "sequences": {}}
    for scale in scales:
        std = noise_std(scale, num_actions, learned_std, channels)
        res = evaluate(SampledPolicy(inference, std, seed), hand, corpus, env_cfg, sim_cfg, criteria=criteria,
                       repeats=repeats, perturb=perturb, seed=seed)
        out["results"][str(scale)] = {"std": std.tolist(), **res["overall"]}
        out["sequences"][str(scale)] = res["sequences"]
    return out


def format_noisy(result: dict) -> str:
    """One line per std scale: success rate (with its standard error over repeats), errors."""
    what = "x the learned std" if result["learned_std"] is not None else "std"
    lines = [f"noise on {result['channels']} channels; {result['repeats']} rollout(s) per sequence",
             f"{what:>18}  {'success %':>16}  {'T_err cm':>8}  {'R_err rad':>9}  {'E_finger cm':>11}"]
    for scale, o in result["results"].items():
        sem = f" +- {o['success_rate_sem']:.1f}" if "success_rate_sem" in o else ""
        rate = f"{o['success_rate']:.1f}{sem}"
        lines.append(f"{scale:>18}  {rate:>16}  {o['T_err_all']:>8.2f}  "
                     f"{o['R_err_all']:>9.3f}  {o['E_finger_all']:>11.2f}")
    return "\n".join(lines)


def write_noisy(out_dir: Path, split: str, result: dict) -> None:
    """``<out>/<split>_noisy.json`` and ``.txt`` (the table of :func:`format_noisy`)."""
    write_report(out_dir, f"{split}_noisy", result, format_noisy(result))
