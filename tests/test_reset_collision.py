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
    env = _env("reset_worlds")  # the default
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


def test_park_unmasked_geoms_matches_numpy():
    import warp as wp

    from dexplore.sim.reset import park_unmasked_geoms

    rng = np.random.default_rng(0)
    n, g = 3, 7
    xpos = rng.normal(size=(n, g, 3)).astype(np.float32)
    moves = np.array([0, 1, 1, 1, 0, 1, 1], np.int32)
    mask = np.array([1, 0, 0], np.int32)
    xa = wp.array(xpos, dtype=wp.vec3, device="cpu")
    wp.launch(park_unmasked_geoms, dim=(n, g), inputs=[wp.array(mask, dtype=wp.int32, device="cpu"),
              wp.array(moves, dtype=wp.int32, device="cpu"), 5.0, 2.5], outputs=[xa], device="cpu")
    want = xpos.copy()
    for w in range(n):
        for k in range(g):
            if mask[w] == 0 and moves[k] != 0:
                want[w, k] = (0.0, 0.0, 5.0 + 2.5 * k)
    np.testing.assert_array_equal(xa.numpy(), want)


def _env(reset_collision: str):
    c = load_corpus()
    return DexploreEnv(load_hand("inspire"), Corpus((c.get("box_000"), c.get("cylinder_000"))),
                       EnvConfig(world_count=N, device="cpu"),
                       SimConfig(world_count=N, substeps=2, iterations=8, ls_iterations=4, randomize=False,
                                 reset_collision=reset_collision))


def test_colliding_only_the_reset_worlds_changes_no_observation_and_pools_only_their_contacts():
    """The same actions in two envs, one colliding every world after a reset and one only the
    reset worlds: bitwise the same observations, contacts and states at every step, while the
    second's pass leaves contacts of the reset worlds alone in MuJoCo Warp's pool."""
    every, only = _env("every_world"), _env("reset_worlds")
    pools = {}
    for name, env in (("every", every), ("only", only)):
        collide = env.world._collide

        def collide_and_count(mask=None, env=env, collide=collide, name=name):
            collide(mask)
            d = env.world.solver.mjw_data
            k = int(d.nacon.numpy()[0])
            pools[name] = np.unique(d.contact.worldid.numpy()[:k])

        env.world._collide = collide_and_count
    g = torch.Generator().manual_seed(0)
    resets, others_pooled = 0, 0
    for _ in range(STEPS):
        a = 0.5 * (2.0 * torch.rand(N, every.num_actions, generator=g) - 1.0)
        pools.clear()
        obs_e = every.step(a)[0].clone()
        obs_o = only.step(a)[0].clone()
        torch.testing.assert_close(obs_o, obs_e, rtol=0, atol=0)
        np.testing.assert_array_equal(only.world.contacts.numpy(), every.world.contacts.numpy())
        np.testing.assert_array_equal(only.world.state.joint_q.numpy(), every.world.state.joint_q.numpy())
        np.testing.assert_array_equal(only.world.state.joint_qd.numpy(), every.world.state.joint_qd.numpy())
        done = np.flatnonzero(only._t_done.numpy())
        if "only" in pools:
            assert set(pools["only"]) <= set(done), (pools["only"], done)
            others_pooled += len(set(pools["every"]) - set(done))
            resets += len(done)
    assert resets > 0
    # the every-world pass pooled contacts of worlds that were not reset, so the check can fail
    assert others_pooled > 0


def test_parked_geoms_are_the_ones_kinematics_rewrites():
    """Parking every world moves each geom the build marks as moving, and MuJoCo Warp's next
    kinematics puts every one of them back bit for bit (a static geom parked would stay parked)."""
    import mujoco_warp
    import warp as wp

    w = _env("reset_worlds").world
    s = w.solver
    m, d = s.mjw_model, s.mjw_data
    moves = w._geom_moves.numpy().astype(bool)
    assert moves.sum() == len(moves) - 1  # the bundled table is the only static geom
    w._collide()
    before = d.geom_xpos.numpy().copy()
    w._collide(wp.zeros(N, dtype=wp.int32))  # no world collided: every moving geom parked
    parked = d.geom_xpos.numpy()
    assert (parked[:, moves] != before[:, moves]).any(axis=2).all()
    np.testing.assert_array_equal(parked[:, ~moves], before[:, ~moves])
    assert int(d.nacon.numpy()[0]) == 0  # nothing left to collide
    with s._scoped_mujoco_warp_execution():
        mujoco_warp.kinematics(m, d)
    np.testing.assert_array_equal(d.geom_xpos.numpy(), before)
