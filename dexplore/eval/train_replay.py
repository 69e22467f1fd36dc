"""Training's own success test, replayed: a policy plays the *training* env.

The env is built as training builds it, its RSE state (envelopes, start weights, start cache, ADR)
loaded from a full training checkpoint; criteria I-V end episodes and worlds reset from the start
distribution as in training, with PPO's sampled actions (:class:`dexplore.eval.noisy.SampledPolicy`
with the policy's learned std) or the mean action alone. Each world's first episode starts at frame
0 with the palm initialization (``reset_for_evaluation``), as an evaluation rollout does, but is
judged by training's criteria. Counted over ``steps`` control steps:

- ``success_among_ended`` [%]: episodes that reached their sequence's end (``time_out``) among
  those that ended (training's logged ``success_rate``);
- ``success_from_frame_0`` [%]: the same among the episodes that started at frame 0 (training's
  ``success_from_frame_0``);
- ``first_episode_success`` [%]: among the worlds whose first episode ended;
- ``mean_beyond_1_share``: per action channel, the share of world-steps whose raw mean lies beyond
  +-1 (where the noise cannot move the clamped action).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from .errors import EvalInputError
from .report_files import write_report

__all__ = ["format_train_replay", "replay_training_env", "training_env", "training_env_state", "write_train_replay"]


def training_env_state(checkpoint: dict, path: Path) -> dict:
    """The env state (rank 0) of a full training checkpoint; a policy-only file (or any other)
    raises :class:`EvalInputError` naming ``path``."""
    try:
        return checkpoint["per_rank"][0]["extra_state"]["env"]
    except (KeyError, IndexError, TypeError):
        raise EvalInputError(f"{path}: holds no training env state (a policy-only checkpoint?); the training-env "
                             f"replay needs a full training checkpoint (its envelopes and start cache)") from None


def training_env(hand, corpus, env_cfg, sim_cfg, env_state: dict | None = None):
    """The training env of ``env_cfg.world_count`` worlds over ``corpus`` (the training split), its
    RSE state loaded from ``env_state`` (:func:`training_env_state`; None: a fresh env's) and every
    world reset from it, as a resumed training starts."""
    from dexplore.env import DexploreEnv

    env = DexploreEnv(hand, corpus, env_cfg, sim_cfg)
    if env_state is not None:
        env.load_state_dict(env_state)
        env.reset()
    return env


@torch.no_grad()
def replay_training_env(env, policy, steps: int) -> dict:
    """Play ``steps`` control steps of ``env`` (:func:`training_env`) with ``policy`` (raw obs ->
    action; a :class:`dexplore.eval.noisy.SampledPolicy` for training's sampled actions), every
    world first restarted at frame 0 of its sequence. Returns the counts of the module docstring
    (``mean_beyond_1_share`` only for a policy that keeps its ``last_mean``) with ``worlds``,
    ``steps``, ``randomize``."""
    if steps < 1:
        raise ValueError(f"replay_training_env: steps must be >= 1, got {steps}")
    enabled = env.enabled.numpy().copy()  # training's criteria; reset_for_evaluation switches them off
    obs = env.reset_for_evaluation(env.seq.numpy().copy())
    env.auto_reset = True
    env.enabled.assign(enabled)
    n = env.num_envs
    ended = succeeded = ended0 = succeeded0 = 0
    first_done, first_ok = np.zeros(n, bool), np.zeros(n, bool)
    first_length = np.zeros(n, np.int64)
    saturated = torch.zeros(env.num_actions)
    keeps_mean = hasattr(policy, "last_mean")
    for t in range(steps):
        obs, _, done, extras = env.step(policy(obs))
        if keeps_mean:
            saturated += (policy.last_mean.abs() > 1.0).float().sum(0).cpu()
        d, ok = done.cpu().numpy(), extras["time_outs"].cpu().numpy()
        start0 = env.ended_start_frame.numpy() == 0
        ended += int(d.sum())
        succeeded += int((d & ok).sum())
        ended0 += int((d & start0).sum())
        succeeded0 += int((d & ok & start0).sum())
        new = d & ~first_done
        first_ok[new] = ok[new]
        first_length[new] = t + 1
        first_done |= d

    def rate(k: int, of: int) -> float | None:
        return 100.0 * k / of if of else None

    out = {"worlds": n, "steps": steps, "randomize": bool(env.world.cfg.randomize),
           "episodes_ended": ended, "episodes_succeeded": succeeded,
           "success_among_ended": rate(succeeded, ended),
           "ended_from_frame_0": ended0, "succeeded_from_frame_0": succeeded0,
           "success_from_frame_0": rate(succeeded0, ended0),
           "first_episodes_ended": int(first_done.sum()), "first_episodes_succeeded": int(first_ok.sum()),
           "first_episode_success": rate(int(first_ok.sum()), int(first_done.sum())),
           "first_episode_steps": [int(x) if x else None for x in first_length]}
    if keeps_mean:
        out["mean_beyond_1_share"] = (saturated / (steps * n)).tolist()
    return out


def format_train_replay(res: dict) -> str:
    """A few lines: the three success rates with their counts and the saturated-channel share."""
    def pct(k: str) -> str:
        return "-" if res[k] is None else f"{res[k]:.1f} %"

    action = {True: "the mean action", False: "sampled actions (mean + learned std)"}.get(res.get("mean_action"), "")
    lines = [
        f"training env: {res['worlds']} worlds x {res['steps']} steps, {action}, "
        f"material {'randomized' if res['randomize'] else 'nominal'}",
        f"success among ended episodes: {pct('success_among_ended')} "
        f"({res['episodes_succeeded']}/{res['episodes_ended']})",
        f"success from frame 0:         {pct('success_from_frame_0')} "
        f"({res['succeeded_from_frame_0']}/{res['ended_from_frame_0']})",
        f"first episode of each world:  {pct('first_episode_success')} "
        f"({res['first_episodes_succeeded']} of the {res['first_episodes_ended']} that ended)"]
    sat = res.get("mean_beyond_1_share")
    if sat:
        lines.append(f"raw mean beyond +-1: {100 * float(np.mean(sat)):.1f} % of world-steps over all channels, "
                     f"up to {100 * max(sat):.1f} % on one")
    return "\n".join(lines)


def write_train_replay(out_dir: Path, res: dict) -> None:
    """``<out>/train_replay.json`` and ``.txt`` (the lines of :func:`format_train_replay`)."""
    write_report(out_dir, "train_replay", res, format_train_replay(res))
