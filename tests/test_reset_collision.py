"""The contact read-out C after an auto-reset step. The world's reset (`HandObjectWorld.reset`)
collides every world; the env lets only the reset worlds take those contacts (the contacts of
their new state, not the previous episode's). Every other world keeps its last substep's C, the
one this step's reward and terminations judged, so that C means the same whether or not a reset
happened in the step (training resets worlds in nearly every step, evaluation never does)."""

from __future__ import annotations

import numpy as np
import torch

from dexplore.assets import load_hand
from dexplore.data.corpus import Corpus, load_corpus
from dexplore.env import DexploreEnv, EnvConfig
from dexplore.sim.config import SimConfig

N, STEPS = 4, 24


def test_observed_contacts_are_the_judged_ones_and_reset_worlds_are_collided_afresh():
    c = load_corpus()
    env = DexploreEnv(load_hand("inspire"), Corpus((c.get("box_000"), c.get("cylinder_000"))),
                      EnvConfig(world_count=N, device="cpu"),
                      SimConfig(world_count=N, substeps=2, iterations=8, ls_iterations=4, randomize=False))
    w = env.world
    after_substeps = {}
    advance = w._advance

    def advance_and_keep():
        advance()
        after_substeps["contacts"] = w.contacts.numpy().copy()

    w._advance = advance_and_keep
    g = torch.Generator().manual_seed(0)
    fresh_differs, resets = 0, 0
    for _ in range(STEPS):
        env.step(0.5 * (2.0 * torch.rand(N, env.num_actions, generator=g) - 1.0))
        done = env._t_done.numpy().astype(bool)
        observed = w.contacts.numpy().copy()
        # worlds that went on: the substeps' own contacts, the ones the reward saw
        np.testing.assert_array_equal(observed[~done], after_substeps["contacts"][~done])
        w._collide()  # collide the current state of every world
        w._readouts()
        fresh = w.contacts.numpy().copy()
        # reset worlds: the contacts of their new state
        np.testing.assert_array_equal(observed[done], fresh[done])
        resets += int(done.sum())
        fresh_differs += int((fresh[~done] != observed[~done]).any(1).sum())
        w.contacts.assign(observed)  # leave the env as the step left it
    assert resets > 0
    # the two rules differ on this rollout, so the check above tells them apart
    assert fresh_differs > 0
