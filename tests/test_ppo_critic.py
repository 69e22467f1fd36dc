"""The critic's loss and rate: value clipping off, scale-aware (hand-computed), absolute, and the
critic's own learning rate next to the actor's KL-adaptive one."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from rollout_helpers import random_rollout
from test_learn_toy_env import PointEnv
from dexplore.learn import OnPolicyRunner, PPOConfig, RunnerConfig
from dexplore.learn.errors import CheckpointError
from dexplore.learn.models import ActorCritic
from dexplore.learn.ppo import PPO, value_clip_range, value_loss
from dexplore.learn.storage import RolloutStorage

# Returns (10, 70, 10, 70): root mean square sqrt((100 + 4900) / 2) = 50, so clip_param 0.2
# scales to +-10.
RETURNS = torch.tensor([10.0, 70.0, 10.0, 70.0])


def test_scale_aware_clip_fires_at_the_scaled_bound():
    assert value_clip_range(RETURNS, 0.2, "return_rms") == pytest.approx(10.0)
    assert value_clip_range(RETURNS, 0.2, "absolute") == 0.2
    # sample 0: old 40 -> V 45 (a move of 5, inside 10), R 50: 5^2 = 25 either way
    # sample 1: old 30 -> V 45 (a move of 15, clipped to 40), R 50: max(5^2, 10^2) = 100
    old, values, ret = torch.tensor([40.0, 30.0]), torch.tensor([45.0, 45.0]), torch.tensor([50.0, 50.0])
    scaled = value_loss(values, old, ret, value_clip_range(RETURNS, 0.2, "return_rms"), clipped=True)
    torch.testing.assert_close(scaled, torch.tensor((25.0 + 100.0) / 2))
    # in return units the clip is 0.2: both are clipped, to 40.2 (9.8^2 = 96.04) and 30.2 (19.8^2 = 392.04)
    absolute = value_loss(values, old, ret, value_clip_range(RETURNS, 0.2, "absolute"), clipped=True)
    torch.testing.assert_close(absolute, torch.tensor((96.04 + 392.04) / 2))


def _batch(ac: ActorCritic, returns_offset: float, t: int = 4, n: int = 8) -> RolloutStorage:
    g = torch.Generator().manual_seed(0)
    st = random_rollout(ac, t, n, g)
    with torch.no_grad():
        st.returns.copy_(st.values + returns_offset + torch.randn(t, n, generator=g))
        st.advantages.copy_(torch.randn(t, n, generator=g))
    return st


@pytest.mark.parametrize("clipped", [False, True])
def test_value_loss_with_clipping_off_is_the_plain_mse(clipped):
    """One epoch, one mini-batch: the reported value loss is that of the critic before its step.
    The rollout's values sit 20 below the critic's, so the critic has already moved 20 from them,
    past the clip (0.2 times the returns' RMS, ~12): clipping off, the loss is the plain MSE;
    on, the pessimistic loss of the clipped values, which sit ~8 farther below the returns."""
    torch.manual_seed(0)
    ac = ActorCritic(3, 2, (16,), (16,), "elu")
    st = _batch(ac, 60.0)
    st.values.sub_(20.0)
    with torch.no_grad():
        mse = float(((st.returns - ac.evaluate(st.obs)) ** 2).mean())
    cfg = PPOConfig(num_learning_epochs=1, num_mini_batches=1, use_clipped_value_loss=clipped,
                    value_clip_scale="return_rms")
    out = PPO(ac, cfg).update(st)
    if clipped:
        assert out["value_loss"] > mse + 500.0  # (d + 8)^2 - d^2 with d ~ 60
    else:
        assert out["value_loss"] == pytest.approx(mse, rel=1e-6)
    assert out["value_clip_range"] == pytest.approx(0.2 * float(st.returns.pow(2).mean().sqrt()), rel=1e-6)


def test_critic_rate_stays_fixed_while_the_kl_rule_moves_the_actor():
    torch.manual_seed(0)
    ac = ActorCritic(3, 2, (16,), (16,), "elu")
    ppo = PPO(ac, PPOConfig(learning_rate=1e-3, critic_learning_rate=2e-4, num_learning_epochs=2, num_mini_batches=2,
                         desired_kl=1.0))  # the KL stays under desired / 2: the rate rises 1.5x per batch
    actor, critic = ppo.optimizer.param_groups
    assert {id(p) for p in critic["params"]} == {id(p) for p in ac.critic.parameters()}
    assert any(p is ac.log_std for p in actor["params"])
    out = ppo.update(_batch(ac, 0.0))
    assert out["learning_rate"] == pytest.approx(1e-3 * 1.5**4) and actor["lr"] == out["learning_rate"]
    assert out["critic_learning_rate"] == 2e-4 and critic["lr"] == 2e-4

    shared = PPO(ac, PPOConfig(learning_rate=1e-3, critic_learning_rate=0.0, num_learning_epochs=2,
                               num_mini_batches=2, desired_kl=1.0))
    (group,) = shared.optimizer.param_groups
    out = shared.update(_batch(ac, 0.0))
    assert out["critic_learning_rate"] == out["learning_rate"] == group["lr"] == pytest.approx(1e-3 * 1.5**4)


def test_resume_refuses_an_optimizer_of_the_other_shape(tmp_path: Path):
    """A checkpoint whose critic shared the actor's rate (one parameter group) resumes with
    critic_learning_rate 0 and is refused, naming the field, with its own rate."""
    small = dict(num_steps_per_env=4, num_mini_batches=2, actor_hidden_dims=(8,), critic_hidden_dims=(8,))
    rc = RunnerConfig(progress_bar=False, tensorboard=False)
    old = OnPolicyRunner(PointEnv(num_envs=8, seed=0), PPOConfig(**small, critic_learning_rate=0.0), tmp_path, rc)
    old.learn(1)
    old.close()
    same = OnPolicyRunner(PointEnv(num_envs=8, seed=0), PPOConfig(**small, critic_learning_rate=0.0), tmp_path, rc)
    assert same.resume() == 1
    new = OnPolicyRunner(PointEnv(num_envs=8, seed=0), PPOConfig(**small, critic_learning_rate=3e-4), tmp_path, rc)
    with pytest.raises(CheckpointError, match="critic_learning_rate"):
        new.resume()


@pytest.mark.parametrize("critic_lr", [3e-4, 0.0])
def test_a_large_value_loss_leaves_the_actors_step_alone_with_its_own_group(critic_lr):
    """The same rollout with returns near the values or ~60 above them: with the critic in its own
    group (its own gradient-norm clip), the actor's clipped gradient is the same either way; in the
    shared group the value loss's gradient dominates the global norm and shrinks the actor's."""
    grads = []
    for offset in (0.0, 60.0):
        torch.manual_seed(0)
        ac = ActorCritic(3, 2, (16,), (16,), "elu")
        st = _batch(ac, offset)
        PPO(ac, PPOConfig(num_learning_epochs=1, num_mini_batches=1, critic_learning_rate=critic_lr,
                          max_grad_norm=0.5)).update(st)
        grads.append(torch.cat([p.grad.flatten() for p in ac.actor.parameters()]))
    if critic_lr:
        torch.testing.assert_close(grads[0], grads[1])
    else:
        assert float(grads[1].norm()) < 0.5 * float(grads[0].norm())
