"""Training's own success test on the CPU: a run's policy plays the *training* env (its
envelopes, start distribution and start cache loaded from the checkpoint, criteria I-V
terminating episodes, the material randomized as in training) with PPO's sampled actions (mean +
learned per-channel std) or the mean action alone. Counts the episodes that ended and how many
reached their sequence's end (`time_out`): all of them (training's `success_rate`), those that
started at frame 0 (its `success_from_frame_0`), and the first episode of each world, which
starts at frame 0 with the palm initialization (`reset_for_evaluation`), as evaluation does, but
is judged by training's criteria.

  python train_env_replay.py RUN --worlds 144 --steps 400 --out replay.json [--no-randomize] [--mean]
"""
import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np
import torch
import warp as wp

wp.config.log_level = wp.LOG_WARNING

from dexplore.assets import load_hand  # noqa: E402
from dexplore.learn.policy_file import load_policy  # noqa: E402
from dexplore.learn.run_folder import resolve_run  # noqa: E402
from dexplore.data.corpus import load_run_corpus  # noqa: E402
from dexplore.env import DexploreEnv  # noqa: E402

p = argparse.ArgumentParser()
p.add_argument("run", type=Path)
p.add_argument("--worlds", type=int, default=144)
p.add_argument("--steps", type=int, default=400)
p.add_argument("--seed", type=int, default=0)
p.add_argument("--mean", action="store_true", help="the mean action alone (no sampling noise)")
p.add_argument("--no-randomize", action="store_true", help="nominal material, as evaluation")
p.add_argument("--out", type=Path, required=True)
a = p.parse_args()
run_dir, ckpt, cfg = resolve_run(a.run, "train_env_replay")
mean_policy, ck = load_policy(ckpt, "cpu")  # ck: the whole checkpoint, env state included
inference = mean_policy.__wrapped__  # the InferencePolicy module under load_policy's no_grad wrapper
if "per_rank" not in ck:
    raise SystemExit(f"train_env_replay: {ckpt} is a policy-only checkpoint; the replay needs a full one "
                     f"(its envelopes and start cache)")
std = torch.exp(ck["model"]["log_std"]).float()
hand, corpus = load_hand(cfg.env.hand), load_run_corpus(cfg.corpus, cfg.references)
sub = corpus.subset(cfg.split, 0)
env_cfg = dataclasses.replace(cfg.env, device="cpu", world_count=a.worlds, seed=a.seed)
sim_cfg = dataclasses.replace(cfg.sim, randomize=not a.no_randomize)
env = DexploreEnv(hand, sub, env_cfg, sim_cfg)
env.load_state_dict(ck["per_rank"][0]["extra_state"]["env"])
gen = torch.Generator().manual_seed(a.seed)
env.reset()
# the first episodes: frame 0, palm initialization, each world's sequence kept; then training's
# auto-reset and terminations back on (reset_for_evaluation switches both off)
obs = env.reset_for_evaluation(env.seq.numpy().copy())
env.auto_reset = True
env.enabled.fill_(1)
ended = succeeded = ended0 = succeeded0 = 0
first_done = np.zeros(a.worlds, bool)
saturated = torch.zeros(std.shape[0])  # per channel: steps x worlds with the raw mean beyond +-1
first_ok = np.zeros(a.worlds, bool)
for t in range(a.steps):
    with torch.no_grad():
        # the actor's raw mean, as PPO samples around it (the env clamps to [-1, 1] afterwards):
        # a mean beyond +-1 keeps its channel at the limit whatever the noise
        mu = inference.actor(inference.normalizer(obs))
    saturated += (mu.abs() > 1.0).float().sum(0)
    act = mu if a.mean else mu + std * torch.randn(mu.shape, generator=gen)
    obs, _, done, extras = env.step(act)
    d, ok = done.cpu().numpy(), extras["time_outs"].cpu().numpy()
    start0 = env._t_ended_start.cpu().numpy() == 0
    ended += int(d.sum())
    succeeded += int((d & ok).sum())
    ended0 += int((d & start0).sum())
    succeeded0 += int((d & ok & start0).sum())
    new = d & ~first_done
    first_ok[new] = ok[new]
    first_done |= d
res = {"run": str(a.run), "worlds": a.worlds, "steps": a.steps, "mean_action": a.mean,
       "randomize": not a.no_randomize, "learned_std": std.tolist(),
       "mean_beyond_1_share": (saturated / (a.steps * a.worlds)).tolist(),
       "episodes_ended": ended, "success_among_ended": 100.0 * succeeded / max(ended, 1),
       "ended_from_frame_0": ended0, "success_from_frame_0": 100.0 * succeeded0 / max(ended0, 1),
       "first_episodes_ended": int(first_done.sum()),
       "first_episode_success": 100.0 * float(first_ok[first_done].mean()) if first_done.any() else None}
print(json.dumps({k: ([round(x, 2) for x in v] if isinstance(v, list) else v) for k, v in res.items()}))
a.out.write_text(json.dumps(res, indent=1))
