"""A rollout of a policy on random observations, for the PPO update tests."""

from __future__ import annotations

import torch

from dexplore.learn.models import ActorCritic
from dexplore.learn.storage import RolloutStorage


def random_rollout(ac: ActorCritic, t: int, n: int, generator: torch.Generator) -> RolloutStorage:
    """``t`` steps of ``n`` worlds: observations (n, 3) drawn from ``generator``, the actor's
    sampled actions, its values, zero rewards and no dones; returns and advantages are left for
    the caller to set."""
    st = RolloutStorage(t, n, num_obs=3, num_actions=2, device="cpu")
    with torch.no_grad():
        for i in range(t):
            obs = torch.randn(n, 3, generator=generator)
            actions, logp, mean, std = ac.act(obs)
            st.add(i, obs, actions, logp, ac.evaluate(obs), mean, std, torch.zeros(n), torch.zeros(n))
    return st
