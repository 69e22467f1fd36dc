"""Runner edges: time budget, config errors, resuming with no checkpoint or a reset env."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from test_learn_toy_env import PointEnv
from dexplore.learn import CheckpointError, LearnConfigError, OnPolicyRunner, PPOConfig, RunnerConfig
from dexplore.learn.checkpoint import latest_checkpoint
from dexplore.learn.logger import bar_number, eta_s

CFG = PPOConfig(num_steps_per_env=4, num_mini_batches=2, num_learning_epochs=1, actor_hidden_dims=(8,),
                critic_hidden_dims=(8,))
RCFG = RunnerConfig(save_interval=1000, progress_bar=False, tensorboard=False)


def test_time_budget_stops_and_checkpoints(tmp_path: Path):
    r = OnPolicyRunner(PointEnv(8, step_sleep_s=0.01), CFG, tmp_path, RCFG)
    r.learn(num_iterations=10_000, time_budget_s=0.3)
    assert 1 <= r.iteration < 100
    assert latest_checkpoint(tmp_path / "checkpoints").name == f"model_{r.iteration:06d}.pt"


def test_progress_bar_figures_show_a_dash_until_an_episode_ends():
    assert bar_number(float("nan"), ".3g") == "-" and bar_number(None, ".3f") == "-"
    assert bar_number(12.345, ".3g") == "12.3" and bar_number(0.25, ".3f") == "0.250"


def test_eta_respects_the_time_budget(tmp_path: Path):
    # 10 of 110 iterations in 10 s: 100 s left by iterations, but only 20 s of a 30-s budget
    assert eta_s(10.0, 10, 100, None) == pytest.approx(100.0)
    assert eta_s(10.0, 10, 100, 30.0) == pytest.approx(20.0)
    assert eta_s(40.0, 10, 100, 30.0) == 0.0
    r = OnPolicyRunner(PointEnv(8, step_sleep_s=0.01), CFG, tmp_path, RCFG)
    r.learn(num_iterations=10_000, time_budget_s=0.5)
    assert r._logger.eta is not None and r._logger.eta <= 0.5  # not the ~hours the iteration count implies


def test_mini_batches_must_divide_the_rollout(tmp_path: Path):
    with pytest.raises(LearnConfigError, match="num_mini_batches=3"):
        OnPolicyRunner(PointEnv(8), dataclasses.replace(CFG, num_mini_batches=3), tmp_path, RCFG)


def test_resume_without_checkpoint_fails(tmp_path: Path):
    with pytest.raises(CheckpointError, match="no `latest`"):
        OnPolicyRunner(PointEnv(8), CFG, tmp_path, RCFG).resume()


def test_resume_with_env_reset(tmp_path: Path):
    a = OnPolicyRunner(PointEnv(8), CFG, tmp_path, RCFG)
    a.learn(2)
    a.close()
    b = OnPolicyRunner(PointEnv(8, seed=3), CFG, tmp_path, dataclasses.replace(RCFG, reset_env_on_resume=True))
    assert b.resume() == 2
    for k, v in a.actor_critic.state_dict().items():
        assert torch.equal(v, b.actor_critic.state_dict()[k])
    assert torch.all(b.env.t == 0)  # the checkpoint's env had run 8 steps; reset starts over
    b.learn(3)
    assert b.iteration == 3


def test_nan_log_values_are_left_out_of_the_iteration_mean(tmp_path):
    """An env that reports a rate only on some steps (NaN otherwise): the iteration's value
    is the mean over the reporting steps. Steps alternate NaN, 0.2, NaN, 0.6 -> 0.4."""
    from test_learn_toy_env import PointEnv

    from dexplore.learn import OnPolicyRunner, PPOConfig, RunnerConfig

    class Sparse(PointEnv):
        calls = 0

        def step(self, actions):
            obs, rew, done, extras = super().step(actions)
            Sparse.calls += 1
            value = float("nan") if Sparse.calls % 2 else 0.2 + 0.4 * ((Sparse.calls // 2 + 1) % 2)
            # a second key naming success sorts first; the run's success rate stays success_rate
            extras["log"] = {"success_from_frame_0": torch.tensor(0.9), "success_rate": torch.tensor(value)}
            return obs, rew, done, extras

    env = Sparse(num_envs=4)
    cfg = PPOConfig(num_steps_per_env=4, num_mini_batches=1, actor_hidden_dims=(8,), critic_hidden_dims=(8,))
    runner = OnPolicyRunner(env, cfg, tmp_path, RunnerConfig(progress_bar=False, tensorboard=False))
    m = runner.learn(num_iterations=1)
    runner.close()
    assert m["success_rate"] == pytest.approx(0.4)
    assert m["env/success_from_frame_0"] == pytest.approx(0.9)
