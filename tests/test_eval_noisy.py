"""dexplore.eval.noisy: actions sampled as PPO samples them (around the actor's raw mean, not the
clamped one), the per-channel std, and an evaluation with std 0 that is the deterministic one."""

from __future__ import annotations

import pytest
import torch

from dexplore.eval.noisy import SampledPolicy, evaluate_noisy, format_noisy, noise_std, write_noisy
from dexplore.learn import ActorCritic, EmpiricalNormalizer, InferencePolicy


def tiny_policy(num_obs: int, num_actions: int, gain: float = 1.0) -> InferencePolicy:
    """A random 16-wide actor whose raw mean reaches beyond +-1 (``gain`` scales its last layer)."""
    torch.manual_seed(0)
    ac = ActorCritic(num_obs, num_actions, (16,), (16,), init_noise_std=0.5)
    with torch.no_grad():
        for p in ac.actor.parameters():
            p.normal_(0.0, 0.3)
        ac.actor[-1].weight.mul_(gain)
    return InferencePolicy(EmpiricalNormalizer(num_obs), ac).eval()


def test_noise_std_per_channel():
    learned = torch.linspace(0.1, 1.2, 12)
    assert torch.equal(noise_std(0.3, 12), torch.full((12,), 0.3))
    assert torch.allclose(noise_std(2.0, 12, learned), 2.0 * learned)
    wrist = noise_std(1.0, 12, learned, "wrist")
    assert torch.equal(wrist[:6], learned[:6]) and not wrist[6:].any()
    fingers = noise_std(0.5, 12, None, "fingers")
    assert not fingers[:6].any() and (fingers[6:] == 0.5).all()
    with pytest.raises(ValueError, match="6 actions"):
        noise_std(1.0, 6, learned)
    with pytest.raises(ValueError, match=">= 0"):
        noise_std(-0.1, 12)
    with pytest.raises(ValueError, match="channels"):
        noise_std(0.1, 12, None, "thumb")


def test_samples_around_the_raw_mean_with_the_given_std():
    policy = tiny_policy(5, 4, gain=8.0)
    obs = torch.randn(1, 5).expand(40000, 5)
    raw = policy.actor(policy.normalizer(obs[:1]))[0]
    assert raw.abs().max() > 1.5  # a saturated channel: its clamped mean would be +-1
    std = torch.tensor([0.1, 0.5, 0.0, 1.0])
    a = SampledPolicy(policy, std, seed=3)(obs)
    torch.testing.assert_close(a.mean(0), raw.detach(), atol=0.03, rtol=0.0)
    torch.testing.assert_close(a.std(0), std, atol=0.02, rtol=0.05)
    assert torch.equal(a, SampledPolicy(policy, std, seed=3)(obs))  # the seed fixes the noise
    assert not torch.equal(a, SampledPolicy(policy, std, seed=4)(obs))


def test_std_0_is_the_deterministic_evaluation_and_noise_changes_it(tmp_path):
    from dexplore.assets import load_hand
    from dexplore.data.corpus import Corpus, load_corpus
    from dexplore.data.processing import trim
    from dexplore.env import EnvConfig
    from dexplore.eval.rollout import evaluate
    from dexplore.sim.config import SimConfig

    corpus = Corpus(tuple(trim(load_corpus().get(n), 0, 16) for n in ("box_000", "cylinder_000")))
    hand, env_cfg = load_hand("inspire"), EnvConfig(device="cpu")
    sim = SimConfig(world_count=1, substeps=2, iterations=8, ls_iterations=4)
    from dexplore.env import DexploreEnv

    probe = DexploreEnv(hand, Corpus(corpus.references[:1]), env_cfg, sim)
    policy = tiny_policy(probe.num_obs, probe.num_actions, gain=4.0)
    det = evaluate(policy, hand, corpus, env_cfg, sim)
    res = evaluate_noisy(policy, [0.0, 0.6], hand, corpus, env_cfg, sim, seed=1)
    assert res["sequences"]["0.0"] == det["sequences"]
    assert res["results"]["0.0"]["T_err_all"] == det["overall"]["T_err_all"]
    assert res["results"]["0.0"]["std"] == [0.0] * probe.num_actions
    noisy = res["sequences"]["0.6"]
    assert [r["finger_err"] for r in noisy] != [r["finger_err"] for r in det["sequences"]]
    write_noisy(tmp_path, "train", res)
    lines = (tmp_path / "train_noisy.txt").read_text().splitlines()
    assert lines[0].startswith("noise on all channels") and lines[2].split()[0] == "0.0"
    assert f"{det['overall']['T_err_all']:.2f}" in lines[2]
    assert format_noisy(res) + "\n" == (tmp_path / "train_noisy.txt").read_text()
