"""The env's scopes with per-criterion failure ratios: the config reaches the kernel, the state
keeps the per-criterion counts, and a state of the two-column layout loads or is refused."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
import warp as wp

from dexplore.assets import load_hand
from dexplore.data.corpus import Corpus, load_corpus
from dexplore.env import DexploreEnv, EnvConfig
from dexplore.env.scopes import ReferenceScopes
from dexplore.sim.config import SimConfig

SIM = SimConfig(world_count=1, substeps=2, iterations=8, ls_iterations=4, randomize=False)


@pytest.fixture(scope="module")
def env():
    c = load_corpus()
    corpus = Corpus((c.get("box_000"),))
    return DexploreEnv(load_hand("inspire"), corpus, EnvConfig(world_count=2, device="cpu", scope_min_visits=1.0), SIM)


def _counts(scopes: ReferenceScopes) -> np.ndarray:
    """40 rollouts through frames 0-2, 20 of them failed: 20 by contacts, 5 of those also by
    the object's position."""
    r = np.zeros(tuple(scopes.rollouts.shape), np.float32)
    r[0, :3, 0], r[0, :3, 1], r[0, :3, 2 + 4], r[0, :3, 2 + 1] = 40.0, 20.0, 20.0, 5.0
    return r


@pytest.mark.parametrize("rule", ["per_criterion", "any"])
def test_fold_tightens_each_envelope_by_its_own_ratio(env, rule):
    cfg = dataclasses.replace(env.cfg, scope_failure_ratio=rule)
    scopes = ReferenceScopes(env.bank, cfg, "cpu")
    wp.to_torch(scopes.rollouts_delta).copy_(torch.from_numpy(_counts(scopes)))
    scopes.fold_and_update()
    kinit, kmin = np.array(cfg.kappa_init), np.array(cfg.kappa_min)
    ratio = np.array([0, 5, 0, 0, 20]) / 40 if rule == "per_criterion" else np.full(5, 0.5)
    np.testing.assert_allclose(scopes.envelope.numpy()[0, :3], np.broadcast_to(np.clip(kinit * ratio, kmin, kinit),
                                                                               (3, 5)), rtol=1e-6)
    np.testing.assert_allclose(scopes.envelope.numpy()[0, 3:], np.broadcast_to(kinit, (scopes.envelope.shape[1] - 3, 5)))
    assert scopes.state_dict()["failure_ratio"] == rule


def test_two_column_state_loads_under_any_and_is_refused_per_criterion(env):
    per = ReferenceScopes(env.bank, dataclasses.replace(env.cfg, scope_failure_ratio="per_criterion"), "cpu")
    wp.to_torch(per.rollouts_delta).copy_(torch.from_numpy(_counts(per)))
    per.fold_and_update()
    state = per.state_dict()
    assert state["rollouts"].shape[-1] == 7
    old = {k: v for k, v in state.items() if k != "failure_ratio"}
    old["rollouts"], old["rollouts_delta"] = state["rollouts"][..., :2].clone(), state["rollouts_delta"][..., :2].clone()
    with pytest.raises(ValueError, match="scope_failure_ratio='any'"):
        per.load_state_dict(old)
    anyr = ReferenceScopes(env.bank, dataclasses.replace(env.cfg, scope_failure_ratio="any"), "cpu")
    anyr.load_state_dict(old)
    got = anyr.state_dict()
    assert torch.equal(got["rollouts"][..., :2], old["rollouts"]) and not got["rollouts"][..., 2:].any()
    assert torch.equal(got["kappa"], state["kappa"])
    # and it goes on under the any-criterion rule, as the run that wrote it did
    anyr.fold_and_update()
    r = old["rollouts"][0, 0].numpy()
    want = np.clip(np.array(env.cfg.kappa_init) * r[1] / r[0], env.cfg.kappa_min, env.cfg.kappa_init)
    np.testing.assert_allclose(anyr.envelope.numpy()[0, 0], want, rtol=1e-5)
