"""PPO end to end: it solves the 1-D point-reaching toy env, and logs what it should."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from test_learn_toy_env import EPISODE_LENGTH, PointEnv
from dexplore.learn import OnPolicyRunner, PPOConfig, RunnerConfig
from dexplore.learn.errors import LearnConfigError


def final_distance(policy, n: int = 256) -> float:
    """Mean |target - pos| after a deterministic episode from fresh random starts."""
    env = PointEnv(num_envs=n, seed=123)
    obs = env.reset()
    with torch.no_grad():
        for _ in range(EPISODE_LENGTH - 1):  # the 20th step would time out and reset
            obs, *_ = env.step(policy(obs))
    return float((env.target - env.pos).abs().mean())


def test_ppo_solves_point_reaching(tmp_path: Path):
    env = PointEnv(num_envs=64, seed=0)
    cfg = PPOConfig(num_steps_per_env=20, num_mini_batches=4, actor_hidden_dims=(32, 32),
                    critic_hidden_dims=(32, 32), learning_rate=3e-3, entropy_coef=0.0)
    runner = OnPolicyRunner(env, cfg, tmp_path, RunnerConfig(save_interval=100, progress_bar=False))
    before = final_distance(runner.inference_policy())
    last = runner.learn(30)
    runner.close()
    after = final_distance(runner.inference_policy())
    # Standing still leaves the start-target gap: E|U(-1,1) - U(-.5,.5)| ~ 0.57. A policy
    # that walks to the target at 0.2 per step gets within a few cm in 19 steps.
    assert before > 0.45 and after < 0.08, (before, after)
    lines = [json.loads(x) for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [m["iteration"] for m in lines] == list(range(1, 31))
    assert lines[-1]["mean_episode_return"] > lines[0]["mean_episode_return"] + 5.0
    for key in ("env_steps_per_s", "learning_rate", "kl", "value_loss", "surrogate_loss", "entropy",
                "success_rate", "env/distance", "env/fail_rate", "mean_episode_length"):
        assert key in last and key in lines[-1], key
    assert last["env_steps"] == 30 * 20 * 64
    assert float(env.max_abs_action) == 1.0  # samples go past 1 with std ~0.4; the env sees them clipped
    assert any(p.name.startswith("events.out.tfevents") for p in (tmp_path / "tensorboard").iterdir())
    assert json.loads((tmp_path / "config.json").read_text())["ppo"]["num_steps_per_env"] == 20


def test_value_normalization_lets_the_critic_keep_up(tmp_path: Path):
    """The critic on normalized returns still solves the task, and it explains most of the
    return variance after 40 iterations, where the critic on raw returns (values up to ~100
    here) under the old recipe, an absolute +-0.2 value clip and the actor's rate, explains
    little: the returns it bootstraps stay low."""
    fit = {}
    for normalize in (False, True):
        env = PointEnv(num_envs=64, seed=0)
        cfg = PPOConfig(num_steps_per_env=20, num_mini_batches=4, actor_hidden_dims=(32, 32),
                        critic_hidden_dims=(32, 32), learning_rate=3e-3, entropy_coef=0.0, normalize_value=normalize,
                        value_clip_scale="absolute", critic_learning_rate=0.0)
        runner = OnPolicyRunner(env, cfg, tmp_path / str(normalize),
                                RunnerConfig(save_interval=100, progress_bar=False, tensorboard=False))
        last = runner.learn(40)
        runner.close()
        assert final_distance(runner.inference_policy()) < 0.08
        fit[normalize] = (last["value_explained_variance"], last["mean_return_target"])
    assert fit[True][0] > 0.6 and fit[False][0] < 0.4, fit  # measured: 0.90 against 0.14
    assert fit[True][1] > fit[False][1] + 20.0, fit  # 80.6 against 38.2 (the true value is ~95)


@pytest.mark.parametrize("clip, critic_lr", [("return_rms", 3e-3), ("off", 3e-3), ("return_rms", 0.0)])
def test_the_raw_critic_keeps_up_with_a_scale_aware_clip(tmp_path: Path, clip, critic_lr):
    """The critic on raw returns, with the clip scaled by the returns' RMS (or no clip), at its own
    fixed rate or the actor's, explains most of the return variance where the old recipe's
    explains little (the test above), and its targets grow toward the true value (~95)."""
    env = PointEnv(num_envs=64, seed=0)
    cfg = PPOConfig(num_steps_per_env=20, num_mini_batches=4, actor_hidden_dims=(32, 32), critic_hidden_dims=(32, 32),
                    learning_rate=3e-3, entropy_coef=0.0, use_clipped_value_loss=clip != "off",
                    value_clip_scale="return_rms", critic_learning_rate=critic_lr)
    runner = OnPolicyRunner(env, cfg, tmp_path, RunnerConfig(save_interval=100, progress_bar=False, tensorboard=False))
    last = runner.learn(40)
    runner.close()
    assert final_distance(runner.inference_policy()) < 0.08
    assert last["value_explained_variance"] > 0.6 and last["mean_return_target"] > 60.0, last
    if critic_lr:
        assert last["critic_learning_rate"] == critic_lr and last["learning_rate"] != critic_lr
    else:
        assert last["critic_learning_rate"] == last["learning_rate"]


def test_fixed_noise_std_holds_while_the_mean_learns(tmp_path: Path):
    """learn_noise_std=False: the std stays at init_noise_std through every update (also
    under the entropy bonus, which would raise a learned std), and the mean still improves."""
    cfg = dict(num_steps_per_env=20, num_mini_batches=4, actor_hidden_dims=(32, 32), critic_hidden_dims=(32, 32),
               learning_rate=3e-3, entropy_coef=0.05, init_noise_std=0.3)
    stds = {}
    for learn in (True, False):
        env = PointEnv(num_envs=64, seed=0)
        runner = OnPolicyRunner(env, PPOConfig(**cfg, learn_noise_std=learn), tmp_path / str(learn),
                                RunnerConfig(save_interval=100, progress_bar=False, tensorboard=False))
        before = final_distance(runner.inference_policy())
        runner.learn(15)
        runner.close()
        stds[learn] = runner.actor_critic.action_std.detach().clone()
        assert not learn or runner.actor_critic.log_std.requires_grad
        if not learn:
            assert not runner.actor_critic.log_std.requires_grad
            assert all(p is not runner.actor_critic.log_std for p in runner.ppo.params)
            assert final_distance(runner.inference_policy()) < 0.5 * before
    assert torch.equal(stds[False], torch.full((1,), 0.3).log().exp())
    assert not torch.allclose(stds[True], stds[False])  # the learned one moved


def test_per_action_std_must_match_the_env(tmp_path: Path):
    with pytest.raises(LearnConfigError, match="2 entries, but the env has 1 actions"):
        OnPolicyRunner(PointEnv(num_envs=8, seed=0), PPOConfig(init_noise_std_per_action=(0.5, 0.2)), tmp_path,
                       RunnerConfig(progress_bar=False, tensorboard=False))
    runner = OnPolicyRunner(PointEnv(num_envs=8, seed=0), PPOConfig(num_steps_per_env=4, num_mini_batches=2,
                            actor_hidden_dims=(8,), critic_hidden_dims=(8,), init_noise_std_per_action=(0.2,)),
                            tmp_path / "ok", RunnerConfig(progress_bar=False, tensorboard=False))
    torch.testing.assert_close(runner.actor_critic.action_std, torch.tensor([0.2]))
