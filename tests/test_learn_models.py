"""ActorCritic shapes and the Gaussian policy's log-probabilities (vs torch.distributions)."""

from __future__ import annotations

import math

import pytest
import torch

from dexplore.learn.models import ActorCritic, InferencePolicy
from dexplore.learn.normalizer import EmpiricalNormalizer


def test_actor_critic_shapes_and_log_prob():
    torch.manual_seed(0)
    ac = ActorCritic(5, 3, (16, 8), (12,), "elu", init_noise_std=0.5)
    assert [m.out_features for m in ac.actor if isinstance(m, torch.nn.Linear)] == [16, 8, 3]
    assert [m.out_features for m in ac.critic if isinstance(m, torch.nn.Linear)] == [12, 1]
    obs = torch.randn(7, 5)
    actions, logp, mean, std = ac.act(obs)
    assert actions.shape == mean.shape == std.shape == (7, 3) and logp.shape == (7,)
    torch.testing.assert_close(std, torch.full((7, 3), 0.5))
    # independent oracle: the closed-form diagonal Gaussian log density
    ref = (-((actions - mean) ** 2) / (2 * 0.25) - math.log(0.5) - 0.5 * math.log(2 * math.pi)).sum(-1)
    torch.testing.assert_close(logp, ref)
    lp2, ent, _, _ = ac.evaluate_actions(obs, actions)
    torch.testing.assert_close(lp2, logp)
    torch.testing.assert_close(ent, torch.full((7,), 3 * (0.5 + 0.5 * math.log(2 * math.pi) + math.log(0.5))))
    assert ac.evaluate(obs).shape == (7,)
    torch.testing.assert_close(ac.act_inference(obs), mean)


def test_default_size_is_the_papers_teacher():
    ac = ActorCritic(10, 4)
    widths = [m.out_features for m in ac.actor if isinstance(m, torch.nn.Linear)]
    assert widths == [1024, 1024, 1024, 512, 4] and isinstance(ac.actor[1], torch.nn.ELU)


def test_inference_policy_clips_to_action_range():
    ac = ActorCritic(2, 1, (4,), (4,))
    with torch.no_grad():
        ac.actor[-1].bias.fill_(5.0)  # the mean far outside [-1, 1]
    norm = EmpiricalNormalizer(2)
    norm.update(torch.randn(50, 2) * 3 + 1)
    out = InferencePolicy(norm, ac)(torch.randn(6, 2))
    assert out.shape == (6, 1) and torch.all(out == 1.0)


def test_per_action_initial_std():
    ac = ActorCritic(5, 3, (8,), (8,), init_noise_std=(0.5, 0.2, 0.1))
    _, logp, mean, std = ac.act(torch.randn(4, 5))
    torch.testing.assert_close(std, torch.tensor([[0.5, 0.2, 0.1]]).expand(4, 3))
    with pytest.raises(ValueError, match="2 entries for 3 actions"):
        ActorCritic(5, 3, (8,), (8,), init_noise_std=(0.5, 0.2))
    with pytest.raises(ValueError, match="must be > 0"):
        ActorCritic(5, 2, (8,), (8,), init_noise_std=(0.5, 0.0))
