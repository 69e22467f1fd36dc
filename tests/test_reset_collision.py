"""The env's post-reset collision pass (`HandObjectWorld._collide`, run by every auto-reset
step) refreshes the contact read-out C of every world, reset or not, from the post-step state:
the observation's C is the current state's, not the last substep's (which was collided one
physics step earlier). A step that skipped the pass when no world ended would hand those
worlds the substep's C instead: a different observation, so the skip is not free of effect."""

from __future__ import annotations

import numpy as np
import torch

from dexplore.assets import load_hand
from dexplore.data.corpus import Corpus, load_corpus
from dexplore.env import DexploreEnv, EnvConfig
from dexplore.sim.config import SimConfig

N, STEPS = 4, 24


def test_observed_contacts_are_those_of_the_post_step_state():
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
    differs = 0
    for _ in range(STEPS):
        env.step(0.5 * (2.0 * torch.rand(N, env.num_actions, generator=g) - 1.0))
        kept = ~env._t_done.numpy().astype(bool)
        observed = w.contacts.numpy().copy()
        w._collide()  # collide the current state once more: C must not move
        w._readouts()
        np.testing.assert_array_equal(w.contacts.numpy(), observed)
        differs += int((observed[kept] != after_substeps["contacts"][kept]).any(1).sum())
    # worlds that did not end read a C the substeps' own contacts did not give them
    assert differs > 0
