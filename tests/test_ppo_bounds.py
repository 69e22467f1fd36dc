"""The bounded action model: the bounds loss on the policy mean (value, gradient, and what a PPO
update does with it), and the optional cap on the learned std."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from test_learn_toy_env import PointEnv
from dexplore.learn import OnPolicyRunner, PPOConfig, RunnerConfig
from dexplore.learn.errors import LearnConfigError
from rollout_helpers import random_rollout
from dexplore.learn.models import ActorCritic
from dexplore.learn.ppo import PPO, bounds_loss
from dexplore.learn.storage import RolloutStorage


def test_bounds_loss_hand_case():
    # row 0: 1.5 -> (0.5)^2, -0.3 -> 0, -2.0 -> (1.0)^2: 1.25
    # row 1: 1.0 -> 0 (on the bound), 0.9 -> 0, -1.2 -> (0.2)^2: 0.04
    # batch mean (1.25 + 0.04) / 2 = 0.645; with bound 1.1: row 0 0.16 + 0.81, row 1 0.01: 0.49
    mean = torch.tensor([[1.5, -0.3, -2.0], [1.0, 0.9, -1.2]])
    torch.testing.assert_close(bounds_loss(mean, 1.0), torch.tensor(0.645))
    torch.testing.assert_close(bounds_loss(mean, 1.1), torch.tensor(0.49))
    assert float(bounds_loss(mean.clamp(-1, 1), 1.0)) == 0.0


def test_bounds_loss_gradient_pushes_the_mean_back():
    mean = torch.tensor([[1.5, -0.3, -2.0], [1.0, 0.9, -1.2]], requires_grad=True)
    bounds_loss(mean, 1.0).backward()
    # d/dmean of (1/B) sum: 2 (mean - 1) / 2 above, 2 (mean + 1) / 2 below, 0 inside
    torch.testing.assert_close(mean.grad, torch.tensor([[0.5, 0.0, -1.0], [0.0, 0.0, -0.2]]))
    stepped = mean.detach() - 0.1 * mean.grad  # a descent step moves out-of-range means inward only
    assert stepped[0, 0] < mean[0, 0] and stepped[0, 2] > mean[0, 2] and stepped[1, 2] > mean[1, 2]
    assert torch.equal(stepped[:, 1], mean.detach()[:, 1])


def _saturated_batch(ac: ActorCritic, t: int = 4, n: int = 16) -> RolloutStorage:
    """A rollout on which the actor's mean is ~2 on action 0 and ~-2 on action 1, with zero
    advantages (the surrogate then has no gradient) and returns equal to the values."""
    st = random_rollout(ac, t, n, torch.Generator().manual_seed(0))
    with torch.no_grad():
        st.returns.copy_(st.values)
        st.advantages.zero_()
    return st


@pytest.mark.parametrize("coef", [None, 0.01])
def test_ppo_update_pulls_a_saturated_mean_back(coef):
    torch.manual_seed(0)
    ac = ActorCritic(3, 2, (16,), (16,), "elu", init_noise_std=0.5)
    with torch.no_grad():
        ac.actor[-1].bias.copy_(torch.tensor([2.0, -2.0]))
    st = _saturated_batch(ac)
    extra = {} if coef is None else {"bounds_loss_coef": coef}
    cfg = PPOConfig(num_learning_epochs=5, num_mini_batches=2, schedule="fixed", learning_rate=1e-2, **extra)
    before = ac.act_inference(st.obs.flatten(0, 1)).detach()
    out = PPO(ac, cfg).update(st, torch.Generator().manual_seed(1))
    after = ac.act_inference(st.obs.flatten(0, 1)).detach()
    assert out["mean_beyond_bound"] == 1.0  # every mean of the batch started past +-1
    if coef is None:  # the default, without the bounds loss: nothing moves the mean (zero advantages)
        torch.testing.assert_close(after, before)
        assert out["bounds_loss"] > 1.0
    else:  # the bounds loss pulls both channels toward [-1, 1]
        # (a step of the shared weights may move a few samples out while it pulls the batch in)
        assert (before.abs().mean(0) - after.abs().mean(0) > 0.2).all(), (before.abs().mean(0), after.abs().mean(0))
        assert bounds_loss(after, 1.0) < 0.5 * bounds_loss(before, 1.0)


def test_max_noise_std_caps_the_learned_std(tmp_path: Path):
    """Under a strong entropy bonus the learned std grows past 0.35; with max_noise_std=0.35 it
    stays at or under the cap (and the cap is checked against the initial std)."""
    base = dict(num_steps_per_env=20, num_mini_batches=4, actor_hidden_dims=(32, 32), critic_hidden_dims=(32, 32),
                learning_rate=3e-3, entropy_coef=0.5, init_noise_std=0.3)
    stds = {}
    for cap in (0.0, 0.35):
        runner = OnPolicyRunner(PointEnv(num_envs=64, seed=0), PPOConfig(**base, max_noise_std=cap),
                                tmp_path / str(cap), RunnerConfig(save_interval=100, progress_bar=False,
                                                                  tensorboard=False))
        runner.learn(8)
        runner.close()
        stds[cap] = float(runner.actor_critic.action_std.detach().max())
    assert stds[0.0] > 0.36 and stds[0.35] <= 0.35 + 1e-6, stds
    with pytest.raises(LearnConfigError, match="max_noise_std"):
        PPOConfig(init_noise_std=0.5, max_noise_std=0.4).validate()
    with pytest.raises(LearnConfigError, match="max_noise_std"):
        PPOConfig(init_noise_std_per_action=(0.3, 0.45), max_noise_std=0.4).validate()
    PPOConfig(init_noise_std=0.5, init_noise_std_per_action=(0.3, 0.3), max_noise_std=0.4).validate()  # per action wins
