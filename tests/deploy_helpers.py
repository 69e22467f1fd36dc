"""A tiny run folder (a random teacher with real normalizer statistics) and observations
recorded from the env it would run in, shared by the deployment tests."""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from dexplore.assets import load_hand
from dexplore.data.corpus import load_run_corpus
from dexplore.env import DexploreEnv
from dexplore.env.hand_points import observation_layout
from dexplore.learn.checkpoint import save_checkpoint, write_latest
from dexplore.learn.config import config_to_dict
from dexplore.learn.models import ActorCritic
from dexplore.learn.normalizer import EmpiricalNormalizer
from dexplore.learn.train_config import config_to_json, load_preset


def tiny_config(world_count: int = 2):
    cfg = load_preset("quickstart")
    return dataclasses.replace(cfg, max_sequences=2,
                               env=dataclasses.replace(cfg.env, world_count=world_count, device="cpu"),
                               ppo=dataclasses.replace(cfg.ppo, actor_hidden_dims=(64, 64), critic_hidden_dims=(64, 64)))


def eval_env(cfg, sequences):
    """An evaluation env (randomization off, palm-initialized starts) on ``sequences`` (indices
    into the run's training subset)."""
    hand = load_hand(cfg.env.hand)
    corpus = load_run_corpus(cfg.corpus, cfg.references).subset(cfg.split, cfg.max_sequences)
    env_cfg = dataclasses.replace(cfg.env, world_count=len(sequences))
    env = DexploreEnv(hand, corpus, env_cfg, dataclasses.replace(cfg.sim, randomize=False),
                      world_sequences=np.asarray(sequences))
    env.reset_for_evaluation(np.asarray(sequences))
    return env, corpus


def make_run(run_dir, seed: int = 0, gain: float = 150.0):
    """Write a run folder whose policy is random, its last layer scaled by ``gain`` (the default
    reaches the action bounds, so the clamp and the filter matter), with its normalizer fitted to
    real observations."""
    cfg = tiny_config()
    hand = load_hand(cfg.env.hand)
    layout = observation_layout(hand, cfg.env.horizons)
    num_obs, num_actions = layout[-1][1] + layout[-1][2], hand.num_actions
    torch.manual_seed(seed)
    ac = ActorCritic(num_obs, num_actions, cfg.ppo.actor_hidden_dims, cfg.ppo.critic_hidden_dims, cfg.ppo.activation)
    with torch.no_grad():
        ac.actor[-1].weight.mul_(gain)
    norm = EmpiricalNormalizer(num_obs)
    env, _ = eval_env(cfg, [0, 1])
    obs = env._t_obs.clone()
    norm.update(torch.cat([obs + 0.05 * torch.randn_like(obs) for _ in range(8)]))
    (run_dir / "checkpoints").mkdir(parents=True)
    (run_dir / "train_config.json").write_text(config_to_json(cfg))
    payload = {"format_version": 1, "iteration": 1, "model": ac.state_dict(), "normalizer": norm.state_dict(),
               "config": {"ppo": config_to_dict(cfg.ppo), "runner": config_to_dict(cfg.runner)}}
    save_checkpoint(run_dir / "checkpoints" / "model_000001.pt", payload)
    write_latest(run_dir / "checkpoints", "model_000001.pt")
    return cfg


DISTILL = ["--preset", "quickstart", "--world-count", "2", "--device", "cpu", "--no-progress-bar", "--iterations", "1",
           "--no-evaluate"]
"""`dexplore-distill` flags of a one-iteration student of the quickstart preset's small size."""


def make_student_run(root, extra=()):
    """(teacher TrainConfig, student run folder): a random teacher (`make_run`) distilled for one
    DAgger iteration into a small student in ``root``."""
    from dexplore.cli import distill as distill_cli

    cfg = make_run(root / "teacher", gain=3.0)
    run = root / "student"
    assert distill_cli.main(DISTILL + ["--teacher", str(root / "teacher"), "--run-dir", str(run), *extra]) == 0
    return cfg, run


def record_student(cfg, student, ck, goals, steps: int = 4, seed: int = 0):
    """Steps of the student acting alone in an evaluation env on sequences 0 and 1: per step the
    model inputs (proprio, points, point_mask, goals (concatenated), goal_mask, eps, prev_applied,
    wrist_pose, float32 numpy) and the torch student's clamped action, the env's applied action
    and PD targets."""
    from dexplore.env.student_obs import GOAL_GROUPS, StudentObservation
    from dexplore.learn.student_actor import _obs_config

    env, _ = eval_env(cfg, [0, 1])
    sobs = StudentObservation(env, _obs_config(ck["config"]["student_obs"]), goals=goals, seed=seed)
    sobs.reset()
    g = torch.Generator().manual_seed(seed + 5)
    eps = student.sample_eps(env.num_envs, generator=g)
    views = env.world.torch_views()
    out = []
    for i in range(steps):
        if i:
            sobs.update(env.done if env.auto_reset else env.no_worlds)
        goal_row = torch.cat([sobs.goals[k] for k in GOAL_GROUPS], 1)
        inputs = [sobs.proprio, sobs.points, sobs.point_mask.float(), goal_row, sobs.goal_mask.float(), eps,
                  torch.from_numpy(env.prev_action.numpy()), views["wrist_pose"]]
        rec = {"inputs": [x.detach().clone().float().numpy() for x in inputs]}
        with torch.no_grad():
            action = student.act(sobs.proprio, sobs.points, sobs.point_mask, sobs.goals, sobs.goal_mask, eps)
        rec["action"] = action.clamp(-1.0, 1.0).numpy().copy()
        env.step(action.clamp(-1.0, 1.0))
        rec["applied"], rec["targets"] = views["actions"].numpy().copy(), views["targets"].numpy().copy()
        out.append(rec)
    return out, env
