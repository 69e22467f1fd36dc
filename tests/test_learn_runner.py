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


def _explained_variance(returns: torch.Tensor, values: torch.Tensor) -> float:
    r, v = returns.double().numpy().ravel(), values.double().numpy().ravel()
    return 1.0 - (r - v).var(ddof=1) / r.var(ddof=1)


def test_value_normalization_fits_the_critic_to_unit_scale_returns(tmp_path: Path):
    """normalize_value: after a rollout the stats hold exactly its returns, so the stored
    targets have mean 0 and std 1; mapped back they are the GAE returns of the critic's
    denormalized values; the logged explained variance is computed in return units."""
    from dexplore.learn.storage import compute_gae

    cfg = dataclasses.replace(CFG, normalize_value=True, gamma=0.9, lam=0.8)
    runner = OnPolicyRunner(PointEnv(8), cfg, tmp_path, RCFG)
    runner.obs.copy_(runner.env.reset())
    with torch.no_grad():  # give the critic an output far from zero, as a trained one has
        runner.actor_critic.critic[-1].bias.fill_(3.0)
    runner.value_normalizer.update(torch.tensor([[10.0], [14.0]]))  # mean 12, std 2
    obs_n = runner.normalizer(runner.obs)
    raw = runner.actor_critic.evaluate(obs_n)
    torch.testing.assert_close(runner._values(obs_n), raw * (4.0 + 1e-8) ** 0.5 + 12.0)
    last_obs = None

    def grab_last(env, step):  # the observation after the rollout's last step
        nonlocal last_obs
        last_obs = env._obs.clone()
    runner.add_step_hook(grab_last)
    stats_before = runner.value_normalizer.state_dict()
    stats_before = {k: v.clone() for k, v in stats_before.items()}
    runner._collect()
    st = runner.storage
    n = st.returns.numel()
    assert float(runner.value_normalizer.count) == 2 + n
    # the stats now mix the 2 seeded samples with this rollout's n returns; re-derive them
    scale = float((runner.value_normalizer.var + 1e-8).sqrt())
    mean = float(runner.value_normalizer.mean)
    real_returns, real_values = st.returns * scale + mean, st.values * scale + mean
    std0 = float((stats_before["m2"] / stats_before["count"] + 1e-8).sqrt())
    last_values = runner.actor_critic.evaluate(runner.normalizer(last_obs)).detach() * std0 + float(stats_before["mean"])
    _, want = compute_gae(st.rewards, real_values, st.dones, last_values, cfg.gamma, cfg.lam)
    torch.testing.assert_close(real_returns, want, rtol=1e-4, atol=1e-4)
    # merged stats: (2 samples of mean 12, m2 8) + (n returns): check against NumPy
    import numpy as np
    allr = np.concatenate([[10.0, 14.0], real_returns.double().numpy().ravel()])
    assert abs(mean - allr.mean()) < 1e-4 and abs(scale - allr.std()) < 1e-4
    ev = runner._value_stats["value_explained_variance"]
    assert abs(float(ev) - _explained_variance(real_returns, real_values)) < 1e-4
    metrics = runner.learn(2)
    assert "value_explained_variance" in metrics and "mean_return_target" in metrics


def test_explained_variance_without_value_normalization(tmp_path: Path):
    runner = OnPolicyRunner(PointEnv(8), CFG, tmp_path, RCFG)
    runner.obs.copy_(runner.env.reset())
    runner._collect()
    st = runner.storage
    assert float(runner.value_normalizer.count) == 0  # off: the targets stay in return units
    assert abs(float(runner._value_stats["value_explained_variance"]) - _explained_variance(st.returns, st.values)) < 1e-5
    torch.testing.assert_close(runner._value_stats["mean_return_target"], st.returns.mean())


def test_resume_with_value_normalization_needs_its_stats(tmp_path: Path):
    a = OnPolicyRunner(PointEnv(8), CFG, tmp_path, RCFG)
    a.learn(1)
    a.close()
    b = OnPolicyRunner(PointEnv(8), dataclasses.replace(CFG, normalize_value=True), tmp_path, RCFG)
    with pytest.raises(CheckpointError, match="model_000001.pt: its critic was trained with normalize_value=False"):
        b.resume()
    c = OnPolicyRunner(PointEnv(8), dataclasses.replace(CFG, normalize_value=True), tmp_path / "on", RCFG)
    c.learn(1)
    c.close()
    with pytest.raises(CheckpointError, match="normalize_value=True; resume it with the same setting"):
        OnPolicyRunner(PointEnv(8), CFG, tmp_path / "on", RCFG).resume()
