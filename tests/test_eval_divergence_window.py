"""Evaluation judges each rollout over its own sequence only: every world steps as long as the
longest sequence of the batch, and a world whose physics blows up after its own sequence ended
has completed its attempt (a success stays a success); a blow-up inside the sequence fails it as
"diverged"."""

from __future__ import annotations

import torch

from dexplore.assets import load_hand
from dexplore.data.corpus import Corpus, load_corpus
from dexplore.data.processing import trim
from dexplore.env import EnvConfig
from dexplore.eval.metrics import SuccessCriteria
from dexplore.eval.rollout import evaluate
from dexplore.sim.config import SimConfig


class HoldOpenAndBlowUp:
    """Holds the hand open; at control step ``at`` it raises the world's divergence flag of
    ``worlds`` (as the world's own guard does when the physics blows up)."""

    def __init__(self, worlds: list[int], at: int):
        self.worlds, self.at, self.t = worlds, at, 0

    def bind(self, env):
        self.env, self.t = env, 0

    def __call__(self, obs):
        if self.t == self.at:
            self.env.world.torch_views()["diverged"][self.worlds] = 1
        self.t += 1
        a = torch.zeros(obs.shape[0], self.env.num_actions)
        a[:, 6:] = -1.0
        return a


def test_a_blow_up_after_the_sequence_ended_does_not_fail_it():
    c = load_corpus()
    corpus = Corpus((trim(c.get("box_000"), 0, 12), trim(c.get("cylinder_000"), 0, 30)))  # 11 and 29 steps
    loose = SuccessCriteria(max_translation_err=10.0, max_rotation_err=10.0, max_finger_err=10.0)
    out = evaluate(HoldOpenAndBlowUp([0, 1], at=20), load_hand("inspire"), corpus, EnvConfig(device="cpu"),
                   SimConfig(world_count=2, substeps=2, iterations=8, ls_iterations=4), criteria=loose)
    got = {r["name"]: (r["success"], r["ended_by"], r["frames_played"]) for r in out["sequences"]}
    assert got["box_000"] == (True, "", 11)  # its 11 steps were over at step 20
    assert got["cylinder_000"] == (False, "diverged", 29)  # step 20 of its 29
