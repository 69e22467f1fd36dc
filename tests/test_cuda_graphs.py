"""CUDA graphs of the world and the env (skipped without a CUDA device): the world captures
nothing at build, `step()` captures on its first call and replays the same physics as eager
calls; the env's step is one graph of its own that holds the world's control step."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import warp as wp

from dexplore.assets import load_hand
from dexplore.assets.objects import load_object
from dexplore.sim.config import SimConfig
from dexplore.sim.world import HandObjectWorld

pytestmark = pytest.mark.gpu
N = 2


def _start(world):
    n, J = world.cfg.world_count, world.finger_count
    wrist = np.tile([0.0, 0.0, 0.3, 0, np.sqrt(0.5), 0, np.sqrt(0.5)], (n, 1))  # in the air, no contacts
    fq = np.tile(np.clip(0.0, world.layout.finger_lower, world.layout.finger_upper), (n, 1))
    obj = np.zeros((n, 7)); obj[:, 2] = 0.05; obj[:, 6] = 1.0
    world.reset(np.ones(n, bool), wrist, fq, obj)


def _roll(world, step, actions):
    _start(world)
    out = []
    for a in actions:
        world.actions.assign(a)
        step()
        out.append(np.concatenate([world.wrist_pose.numpy(), world.joint_q.numpy(),
                                   world.keypoints.numpy().reshape(N, -1)], 1))
    return np.stack(out)


def test_world_graph_replays_the_eager_step():
    cfg = SimConfig(world_count=N, substeps=4, device="cuda:0", randomize=False)
    world = HandObjectWorld.build(load_hand("inspire"), [load_object("box")], np.zeros(N, int), cfg)
    assert world.graph is None  # nothing captured at build
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-0.3, 0.3, (N, world.action_dim)).astype(np.float32) for _ in range(6)]
    with wp.ScopedDevice("cuda:0"):
        eager = _roll(world, world._simulate, actions)
        graphed = _roll(world, world.step, actions)
    assert world.graph is not None
    np.testing.assert_allclose(graphed, eager, atol=1e-4)
    assert np.abs(eager[-1] - eager[0]).max() > 1e-3  # the hand moved
    world.set_substeps(2)
    assert world.graph is None
    world.step()
    assert world.graph is not None


def test_env_step_is_one_graph_holding_the_world_step():
    from dexplore.data.corpus import Corpus, load_corpus
    from dexplore.env import DexploreEnv, EnvConfig

    c = load_corpus()
    env = DexploreEnv(load_hand("inspire"), Corpus((c.get("box_000"),)), EnvConfig(world_count=N, device="cuda:0"),
                      SimConfig(world_count=N, substeps=2, randomize=False))
    for _ in range(3):
        obs, rew, done, _ = env.step(torch.zeros(N, env.num_actions, device="cuda:0"))
    torch.cuda.synchronize()
    assert env._graph is not None and env.world.graph is None
    assert torch.isfinite(obs).all() and torch.isfinite(rew).all()
