"""dexplore.eval.train_replay: the training env played from frame 0 with training's criteria and
resets. A hand held still through a short approach reaches the end of every first episode; a hand
flung away is ended early by the criteria; the counts agree with the env's own per-step log."""

from __future__ import annotations

import pytest
import torch

from dexplore.assets import load_hand
from dexplore.data.corpus import Corpus, load_corpus
from dexplore.data.processing import trim
from dexplore.env import EnvConfig
from dexplore.eval.errors import EvalInputError
from dexplore.eval.train_replay import format_train_replay, replay_training_env, training_env, training_env_state
from dexplore.sim.config import SimConfig

SIM = SimConfig(world_count=1, substeps=2, iterations=8, ls_iterations=4, randomize=False)
STEPS = 11  # the 12-frame sequences' length less one: the first episode ends at the last step


class Scripted:
    """A fixed wrist residual on the 3 position channels, open fingers."""

    def __init__(self, env, wrist: float):
        self.env, self.wrist = env, wrist

    def __call__(self, obs):
        a = torch.zeros(obs.shape[0], self.env.num_actions)
        a[:, :3] = self.wrist
        a[:, 6:] = -1.0
        return a


@pytest.fixture(scope="module")
def env():
    corpus = Corpus(tuple(trim(load_corpus().get(n), 0, 12) for n in ("box_000", "cylinder_000")))
    return training_env(load_hand("inspire"), corpus, EnvConfig(device="cpu", world_count=2, seed=0), SIM)


def test_held_hand_completes_its_first_episodes(env):
    res = replay_training_env(env, Scripted(env, 0.0), STEPS + 6)
    assert res["worlds"] == 2 and res["randomize"] is False
    assert res["first_episodes_ended"] == 2 and res["first_episode_success"] == 100.0
    assert res["first_episode_steps"] == [STEPS, STEPS]  # each ran to its sequence's end
    assert res["ended_from_frame_0"] >= 2 and res["episodes_ended"] >= res["ended_from_frame_0"]
    assert "mean_beyond_1_share" not in res  # a scripted policy has no raw mean
    assert "first episode of each world:  100.0 % (2 of the 2 that ended)" in format_train_replay(res)


def test_flung_hand_is_ended_by_the_criteria(env):
    res = replay_training_env(env, Scripted(env, 1.0), STEPS)
    assert res["first_episodes_ended"] == 2 and res["first_episode_success"] == 0.0
    assert all(s < STEPS for s in res["first_episode_steps"])
    assert res["succeeded_from_frame_0"] == 0 and res["ended_from_frame_0"] >= 2


def test_counts_agree_with_the_env_log(env):
    """Training's logged success_rate per step times the episodes ended that step, summed, is the
    replay's count of succeeded episodes."""
    logged = []
    step = env.step

    def logging_step(actions):
        out = step(actions)
        done = out[2].cpu().numpy()
        if done.any():
            logged.append((int(done.sum()), float(out[3]["log"]["success_rate"])))
        return out

    env.step = logging_step
    try:
        res = replay_training_env(env, Scripted(env, 0.0), 3 * STEPS)
    finally:
        del env.step
    assert sum(n for n, _ in logged) == res["episodes_ended"] > 2
    assert round(sum(n * r for n, r in logged)) == res["episodes_succeeded"]


def test_a_checkpoint_without_env_state_names_the_file(tmp_path):
    with pytest.raises(EvalInputError, match=r"policy.pt: holds no training env state"):
        training_env_state({"model": {}, "policy_only": True}, tmp_path / "policy.pt")
    state = {"scopes": {}, "cache": {}}
    assert training_env_state({"per_rank": [{"extra_state": {"env": state}}]}, tmp_path / "x.pt") is state
