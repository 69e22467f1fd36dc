"""The policy of a checkpoint: loaded for inference (from a training checkpoint or a
policy-only file), or exported alone (no critic, optimizer or RNG state)."""

from __future__ import annotations

from pathlib import Path

import torch

from dexplore.learn.checkpoint import load_checkpoint, save_checkpoint
from dexplore.learn.errors import CheckpointError
from dexplore.learn.models import ActorCritic, InferencePolicy
from dexplore.learn.normalizer import EmpiricalNormalizer

__all__ = ["export_policy", "load_policy"]


def load_policy(checkpoint: Path, device: str):
    """The deterministic policy (raw obs -> action) stored in a checkpoint, a full training
    checkpoint or a policy-only file written by :func:`export_policy`."""
    ck = load_checkpoint(checkpoint, map_location=device)
    try:
        ppo = ck["config"]["ppo"]
        sd = ck["model"]
        num_obs, num_actions = sd["actor.0.weight"].shape[1], sd["log_std"].shape[0]
        ac = ActorCritic(num_obs, num_actions, ppo["actor_hidden_dims"], ppo["critic_hidden_dims"], ppo["activation"])
        norm = EmpiricalNormalizer(num_obs, enabled=ppo["normalize_observations"])
    except (KeyError, TypeError, IndexError, AttributeError) as e:
        raise CheckpointError(f"{checkpoint}: not a dexplore training or policy checkpoint "
                              f"({type(e).__name__}: {e})") from None
    try:  # a policy-only file has no critic: its missing keys are checked below
        missing, unexpected = ac.load_state_dict(sd, strict=not ck.get("policy_only"))
    except RuntimeError as e:  # missing / unexpected keys, or tensors of other shapes
        raise CheckpointError(f"{checkpoint}: its weights do not match its network config "
                              f"({' '.join(str(e).split())[:300]})") from None
    if unexpected or any(not k.startswith("critic.") for k in missing):
        raise CheckpointError(f"{checkpoint}: policy-only file does not match its network "
                              f"(missing {[k for k in missing if not k.startswith('critic.')]}, "
                              f"unexpected {list(unexpected)})")
    try:
        norm.load_state_dict(ck["normalizer"])
    except (KeyError, RuntimeError) as e:  # normalizer of another size than the actor's input
        raise CheckpointError(f"{checkpoint}: its observation normalizer does not fit its actor "
                              f"({num_obs} observations; {type(e).__name__}: {' '.join(str(e).split())[:300]})") from None
    policy = InferencePolicy(norm, ac).to(device).eval()
    return torch.no_grad()(policy), ck


def export_policy(checkpoint: Path, out: Path) -> Path:
    """Write the policy of a training checkpoint alone (actor, action std, observation
    normalizer, configs, iteration; no critic, optimizer or RNG state) to ``out``, atomically.
    ``load_policy`` and so ``dexplore-eval`` read it like a checkpoint: put it at
    ``RUN/checkpoints/<name>.pt`` beside the run's ``train_config.json``, or keep that file with it
    and pass it as ``--config``. The paper's 1024-wide
    actor is ~13 MB in fp32, half of actor plus critic."""
    ck = load_checkpoint(checkpoint)
    model = {k: v for k, v in ck["model"].items() if not k.startswith("critic.")}
    payload = {"format_version": ck.get("format_version", 1), "policy_only": True, "iteration": ck.get("iteration"),
               "model": model, "normalizer": ck["normalizer"], "config": ck["config"]}
    return save_checkpoint(out, payload)
