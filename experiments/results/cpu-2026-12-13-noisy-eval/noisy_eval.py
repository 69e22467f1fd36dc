"""How much does the training-time action noise cost a trained policy? Plays the policy's mean
action plus Gaussian noise of a chosen std (as PPO samples it during training, before the env's
clamp and smoothing) on every sequence of a split from frame 0, with the evaluation's judging
(`dexplore.eval.rollout.evaluate`, repeats with 2-mm palm offsets).

  python noisy_eval.py RUN --std 0.53 0.3 0.2 0.1 --repeats 4 --out noisy.json
  python noisy_eval.py RUN --std 1 --learned --out noisy_learned.json   # the policy's own std

Since session 22 the noise is added to the actor's raw mean, as PPO samples it, and the env
clamps the sum to [-1, 1]. Session 11 added it to the mean already clamped to [-1, 1]
(`--clamped-mean` repeats that): a channel whose raw mean lies beyond +-1 then moves with the
noise, where in training it stays at the limit. Trained policies saturate many channels, so
that overstated what the noise costs (experiments/results/h100-2026-12-14-s22/README.md).
"""
import argparse
import dataclasses
import json
from pathlib import Path

import torch
import warp as wp

wp.config.log_level = wp.LOG_WARNING

from dexplore.assets import load_hand
from dexplore.learn.policy_file import load_policy
from dexplore.learn.run_folder import resolve_run
from dexplore.data.corpus import load_run_corpus
from dexplore.eval.rollout import evaluate

p = argparse.ArgumentParser()
p.add_argument("run", type=Path)
p.add_argument("--std", type=float, nargs="+", required=True)
p.add_argument("--split", default="train")
p.add_argument("--repeats", type=int, default=4)
p.add_argument("--seed", type=int, default=0)
p.add_argument("--channels", choices=["all", "wrist", "fingers"], default="all",
               help="add the noise to every action channel, the 6 wrist ones, or the finger ones")
p.add_argument("--finger-std", type=float, default=None,
               help="with --channels all: this std on the finger channels, --std on the wrist ones")
p.add_argument("--learned", action="store_true",
               help="each --std value scales the policy's learned per-channel std (1: training's noise)")
p.add_argument("--clamped-mean", action="store_true",
               help="session 11's replay: noise added to the mean clamped to [-1, 1] (overstates its cost)")
p.add_argument("--out", type=Path, required=True)
a = p.parse_args()
run_dir, ckpt, cfg = resolve_run(a.run, "noisy_eval")
mean_policy, ck = load_policy(ckpt, "cpu")
inference = mean_policy.__wrapped__  # the InferencePolicy module under load_policy's no_grad wrapper
learned_std = torch.exp(ck["model"]["log_std"]).tolist()
learned = torch.tensor(learned_std)
hand, corpus = load_hand(cfg.env.hand), load_run_corpus(cfg.corpus, cfg.references)
sub = corpus.subset(a.split, 0)
env_cfg = dataclasses.replace(cfg.env, device="cpu")
rows = {"run": str(a.run), "split": a.split, "channels": a.channels, "finger_std": a.finger_std, "repeats": a.repeats,
        "learned_std": learned_std, "std_scales_learned": a.learned, "clamped_mean": a.clamped_mean, "results": {}}
for std in a.std:
    gen = torch.Generator().manual_seed(a.seed)

    @torch.no_grad()
    def policy(obs, std=std, gen=gen):
        mu = mean_policy(obs) if a.clamped_mean or std == 0 else inference.actor(inference.normalizer(obs))
        if std == 0:
            return mu
        scale = std * learned if a.learned else std
        noise = scale * torch.randn(mu.shape, generator=gen, dtype=mu.dtype)
        if a.finger_std is not None:
            noise[:, 6:] *= a.finger_std / std
        if a.channels == "wrist":
            noise[:, 6:] = 0.0
        elif a.channels == "fingers":
            noise[:, :6] = 0.0
        return mu + noise

    res = evaluate(policy, hand, sub, env_cfg, cfg.sim, repeats=a.repeats, perturb=0.002, seed=a.seed)
    o = res["overall"]
    rows["results"][str(std)] = {"success_rate": o["success_rate"], "sem": o.get("success_rate_sem"),
                                 "per_repeat": o.get("success_rate_per_repeat"),
                                 "T_err_all": o["T_err_all"], "E_finger_all": o["E_finger_all"]}
    print(f"std {std}: success {o['success_rate']:.1f} % +- {o.get('success_rate_sem', 0):.1f}, "
          f"per repeat {o.get('success_rate_per_repeat')}, T_err {o['T_err_all']:.2f} cm", flush=True)
    a.out.write_text(json.dumps(rows, indent=1))
