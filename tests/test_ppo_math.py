"""PPO building blocks against hand-computed numbers."""

from __future__ import annotations

import pytest
import torch

from dexplore.learn.ppo import adapt_learning_rate, gaussian_kl, surrogate_loss, value_loss
from dexplore.learn.storage import RolloutStorage, bootstrap_time_outs, compute_gae

# Hand-worked GAE, gamma = lam = 0.5, T = 3 steps, N = 2 envs, last_values = (4, 2).
# env 0: rewards (1, 2, 3), values (0.5, 1, 2); step 1 is a TIME-OUT (done and time_out):
#   bootstrapped reward r1' = 2 + 0.5 * V(s1) = 2 + 0.5 * 1 = 2.5
#   t2: delta = 3 + 0.5 * 4 - 2 = 3                      A2 = 3
#   t1: done, so no look-ahead: delta = 2.5 - 1 = 1.5     A1 = 1.5
#   t0: delta = 1 + 0.5 * 1 - 0.5 = 1; A0 = 1 + 0.25 * 1.5 = 1.375
#   returns = A + V = (1.875, 2.5, 5)
# env 1: rewards (1, 0, 2), values (1, 1, 1); step 0 is a FAILURE (done, no time-out):
#   t2: delta = 2 + 0.5 * 2 - 1 = 2                      A2 = 2
#   t1: delta = 0 + 0.5 * 1 - 1 = -0.5; A1 = -0.5 + 0.25 * 2 = 0
#   t0: done: delta = 1 - 1 = 0                           A0 = 0
#   returns = (1, 1, 3)
REWARDS = torch.tensor([[1.0, 1.0], [2.0, 0.0], [3.0, 2.0]])
VALUES = torch.tensor([[0.5, 1.0], [1.0, 1.0], [2.0, 1.0]])
DONES = torch.tensor([[0.0, 1.0], [1.0, 0.0], [0.0, 0.0]])
TIME_OUTS = torch.tensor([[False, False], [True, False], [False, False]])
LAST = torch.tensor([4.0, 2.0])
ADV = torch.tensor([[1.375, 0.0], [1.5, 0.0], [3.0, 2.0]])
RET = torch.tensor([[1.875, 1.0], [2.5, 1.0], [5.0, 3.0]])


def _bootstrapped_rewards():
    return torch.stack([bootstrap_time_outs(REWARDS[t], VALUES[t], TIME_OUTS[t], 0.5) for t in range(3)])


def test_gae_hand_example():
    adv, ret = compute_gae(_bootstrapped_rewards(), VALUES, DONES, LAST, gamma=0.5, lam=0.5)
    torch.testing.assert_close(adv, ADV)
    torch.testing.assert_close(ret, RET)


def test_storage_returns_and_normalized_advantages():
    st = RolloutStorage(3, 2, num_obs=1, num_actions=1, device="cpu")
    rewards = _bootstrapped_rewards()
    for t in range(3):
        z = torch.zeros(2)
        st.add(t, z[:, None], z[:, None], z, VALUES[t], z[:, None], z[:, None] + 1, rewards[t], DONES[t])
    st.compute_returns(LAST, gamma=0.5, lam=0.5)
    torch.testing.assert_close(st.returns, RET)
    torch.testing.assert_close(st.advantages, (ADV - ADV.mean()) / ADV.std())  # unbiased std, as torch
    batches = list(st.mini_batches(num_mini_batches=2, num_epochs=2))
    assert len(batches) == 4 and all(b.obs.shape == (3, 1) for b in batches)
    # each epoch visits every sample exactly once
    seen = torch.sort(torch.cat([batches[0].returns, batches[1].returns])).values
    torch.testing.assert_close(seen, torch.sort(RET.flatten()).values)


def test_clipped_surrogate_hand_batch():
    # eps = 0.2; ratios r and advantages A; per sample max(-A r, -A clip(r, 0.8, 1.2)):
    #   r 1.5, A  1: max(-1.5, -1.2) = -1.2 (clipped: no gradient)
    #   r 0.5, A  1: max(-0.5, -0.8) = -0.5 (unclipped: d/dlogp = -A r / 4 = -0.125)
    #   r 1.1, A -1: max( 1.1,  1.1) =  1.1 (inside the clip range: d/dlogp = 1.1 / 4)
    #   r 0.7, A -1: max( 0.7,  0.8) =  0.8 (clipped: no gradient)
    # mean = (-1.2 - 0.5 + 1.1 + 0.8) / 4 = 0.05
    ratio = torch.tensor([1.5, 0.5, 1.1, 0.7])
    old = torch.tensor([-1.0, -2.0, 0.3, 0.0])
    logp = (old + ratio.log()).requires_grad_(True)
    adv = torch.tensor([1.0, 1.0, -1.0, -1.0])
    loss = surrogate_loss(logp, old, adv, clip_param=0.2)
    torch.testing.assert_close(loss, torch.tensor(0.05))
    loss.backward()
    torch.testing.assert_close(logp.grad, torch.tensor([0.0, -0.125, 0.275, 0.0]))


def test_value_loss_clipping():
    # sample 0: V 2 from old 1, R 3: plain 1; clipped V 1.2 -> 1.8^2 = 3.24; max 3.24
    # sample 1: V 1.5 from old 1, R 1: plain 0.25; clipped V 1.2 -> 0.04; max 0.25
    values, old, ret = torch.tensor([2.0, 1.5]), torch.tensor([1.0, 1.0]), torch.tensor([3.0, 1.0])
    torch.testing.assert_close(value_loss(values, old, ret, 0.2, clipped=True), torch.tensor((3.24 + 0.25) / 2))
    torch.testing.assert_close(value_loss(values, old, ret, 0.2, clipped=False), torch.tensor((1.0 + 0.25) / 2))


@pytest.mark.parametrize("kl, expected", [(0.03, 1e-3 / 1.5), (0.004, 1.5e-3), (0.01, 1e-3), (0.02, 1e-3),
                                          (0.005, 1e-3)])
def test_adaptive_rate_rule(kl, expected):
    # desired 0.01: strictly above 0.02 divides, strictly below 0.005 multiplies
    assert adapt_learning_rate(1e-3, kl, 0.01, 1e-5, 1e-2) == pytest.approx(expected)


def test_adaptive_rate_bounds():
    assert adapt_learning_rate(1.2e-5, 1.0, 0.01, 1e-5, 1e-2) == 1e-5
    assert adapt_learning_rate(8e-3, 0.0, 0.01, 1e-5, 1e-2) == 1e-2


def test_gaussian_kl_matches_torch():
    g = torch.Generator().manual_seed(0)
    m0, m1 = torch.randn(5, 3, generator=g), torch.randn(5, 3, generator=g)
    s0, s1 = torch.rand(5, 3, generator=g) + 0.2, torch.rand(5, 3, generator=g) + 0.2
    ref = torch.distributions.kl_divergence(torch.distributions.Normal(m0, s0), torch.distributions.Normal(m1, s1))
    torch.testing.assert_close(gaussian_kl(m0, s0, m1, s1), ref.sum(-1))
