"""Our hot path allocates no Warp memory once it has run: the training env's step (task kernels,
observations, the resets inside it, the world's own kernels around the solver) and the vision
student's observation update (camera with every randomization on, point cloud, proprioception,
goals). On the CPU every Warp allocation goes through `CpuDefaultAllocator.allocate`, which this
test counts, by the innermost caller outside Warp: ours must be none. MuJoCo Warp allocates its
own scratch arrays inside each solver and collision call (a CUDA graph bakes them in); those are
counted apart, and seen, so the counter is known to work inside a step."""

from __future__ import annotations

import dataclasses
import os
import traceback
from pathlib import Path

import numpy as np
import pytest
import torch
import warp as wp
from deploy_helpers import tiny_config

from dexplore.assets import load_hand
from dexplore.data.corpus import load_run_corpus
from dexplore.env import DexploreEnv
from dexplore.env.student_obs import StudentObsConfig, StudentObservation


REPO = Path(__file__).resolve().parents[1]
OURS = (str(REPO / "dexplore") + "/", str(REPO / "kernels") + "/")


@pytest.fixture
def count_allocations(monkeypatch):
    """{"ours": [...], "physics": [...]}: bytes of each Warp CPU allocation while the fixture is
    active, by whether its innermost caller outside Warp is this repository's code."""
    from warp._src import context

    seen: dict[str, list[int]] = {"ours": [], "physics": []}
    orig = context.CpuDefaultAllocator.allocate

    def counting(self, size):
        caller = next(f.filename for f in reversed(traceback.extract_stack()[:-1])
                      if f"site-packages{os.sep}warp{os.sep}" not in f.filename)
        seen["ours" if caller.startswith(OURS) or caller == __file__ else "physics"].append(size)
        return orig(self, size)

    monkeypatch.setattr(context.CpuDefaultAllocator, "allocate", counting)
    wp.zeros(4, dtype=float, device="cpu")
    assert len(seen["ours"]) == 1  # the counter sees an allocation, and names this file's as ours
    seen["ours"].clear()
    return seen


def _training_env():
    cfg = tiny_config()
    corpus = load_run_corpus(cfg.corpus, cfg.references).subset(cfg.split, cfg.max_sequences)
    return DexploreEnv(load_hand(cfg.env.hand), corpus, cfg.env, cfg.sim)


def test_env_step_and_its_resets_allocate_nothing(request):
    env = _training_env()
    env.reset()
    gen = torch.Generator().manual_seed(0)
    actions = [torch.rand(env.num_envs, env.num_actions, generator=gen) * 2 - 1 for _ in range(40)]
    for a in actions[:3]:  # warm-up: kernels compiled and loaded
        env.step(a)
    seen = request.getfixturevalue("count_allocations")
    ended = 0
    for a in actions[3:]:
        _, _, done, _ = env.step(a)
        ended += int(done.sum())
    assert ended > 0, "no world reset in the counted steps: the reset path went untested"
    assert seen["physics"], "MuJoCo Warp's scratch arrays went uncounted: the counter missed the step"
    ours = seen["ours"]
    assert ours == [], f"{len(ours)} Warp allocations of ours in {len(actions) - 3} env steps ({sum(ours)} bytes)"


def test_student_observation_update_allocates_nothing(request):
    env = _training_env()
    camera = dataclasses.replace(StudentObsConfig().camera, depth_noise=0.005, pixel_dropout=0.1,
                                 pose_jitter_pos=0.01, pose_jitter_rot=0.05)
    sobs = StudentObservation(env, StudentObsConfig(camera=camera), seed=3)
    env.reset()
    sobs.reset()
    zero = torch.zeros(env.num_envs, env.num_actions)
    for _ in range(2):  # warm-up
        env.step(zero)
        sobs.update()
    seen = request.getfixturevalue("count_allocations")
    before = sobs.proprio.clone()
    for _ in range(3):
        sobs.update()
        sobs.update(env.no_worlds)
    ours = seen["ours"]
    assert ours == [], f"{len(ours)} Warp allocations of ours in 6 observation updates ({sum(ours)} bytes)"
    assert not torch.equal(sobs.proprio, before)  # the updates ran (the history advanced)
    assert np.isfinite(sobs.proprio.numpy()).all()
