"""Automatic domain randomization of the object's material (EnvConfig.adr), on CPU: ranges by
level against a hand-computed oracle; an ADR env starts at the nominal material, widens only
when enough episodes ended with enough successes, pushes the new material into the MuJoCo model,
and round-trips through its state dict."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from dexplore.assets import load_hand
from dexplore.data.corpus import Corpus, load_corpus
from dexplore.env import DexploreEnv, EnvConfig
from dexplore.env.config import EnvConfigError
from dexplore.sim.config import SimConfig
from dexplore.sim.randomize import material_ranges, sample_material

SIM = SimConfig(world_count=1, substeps=2, iterations=8, ls_iterations=4)  # randomization on


def test_material_ranges_shrink_linearly_to_the_nominal_value():
    cfg = SimConfig(world_count=1, friction_scale=(0.7, 1.1), restitution_scale=(0.5, 1.5), density_scale=(0.5, 2.0))
    assert material_ranges(cfg, 0.0) == ((1.0, 1.0), (1.0, 1.0), (1.0, 1.0))
    assert material_ranges(cfg, 1.0) == ((0.7, 1.1), (0.5, 1.5), (0.5, 2.0))
    for (lo, hi), want in zip(material_ranges(cfg, 0.25), ((0.925, 1.025), (0.875, 1.125), (0.875, 1.25))):
        assert (lo, hi) == pytest.approx(want)
    with pytest.raises(ValueError, match="ADR level"):
        material_ranges(cfg, 1.5)
    f, r, d = sample_material(cfg, np.random.default_rng(0), 500, level=0.25)
    assert f.min() >= 0.925 and f.max() <= 1.025 and d.min() >= 0.875 and d.max() <= 1.25
    # level 1 draws exactly what the build-time sampling always drew (same generator calls)
    a = sample_material(cfg, np.random.default_rng(3), 7)
    b = [np.random.default_rng(3).uniform(0.7, 1.1, 7)]
    np.testing.assert_array_equal(a[0], b[0])


def test_adr_config_is_validated():
    for bad in ({"adr_step": 0.0}, {"adr_step": 1.5}, {"adr_success_threshold": 0.0}, {"adr_min_episodes": -1}):
        with pytest.raises(EnvConfigError, match=next(iter(bad))):
            EnvConfig(**bad).validate()


def _object_mass(env) -> np.ndarray:
    """Each world's object mass in the MuJoCo Warp model the solver steps."""
    return env.world.solver.mjw_model.body_mass.numpy()[:, -1].copy()


def test_adr_starts_nominal_widens_on_success_and_round_trips():
    corpus = Corpus((load_corpus().get("box_000"),))
    cfg = EnvConfig(world_count=4, device="cpu", adr=True, adr_step=0.25, adr_success_threshold=0.5,
                    adr_min_episodes=10)
    env = DexploreEnv(load_hand("inspire"), corpus, cfg, SIM)
    rnd = env.world.randomization
    assert env.adr_active and env.adr_level == 0.0
    for scale in (rnd.friction_scale, rnd.restitution_scale, rnd.density_scale):
        np.testing.assert_array_equal(scale, 1.0)
    nominal = _object_mass(env)
    np.testing.assert_allclose(nominal, nominal[0], rtol=1e-6)  # one object, one size: one mass
    # the env counts ended and successful episodes on the device, and hands the increments to
    # the runner's cross-rank sum with the scope counters
    _, _, _, extras = env.step(torch.zeros(4, env.num_actions))
    assert float(extras["log"]["adr_level"]) == 0.0
    delta = env.scope_counters()[-1]
    assert delta is env._adr_delta
    delta.zero_()
    env._t_done.copy_(torch.tensor([1, 1, 0, 1], dtype=torch.int32))
    env._t_time_out.copy_(torch.tensor([1, 0, 0, 1], dtype=torch.int32))
    env._log()
    assert delta.tolist() == [3.0, 2.0]
    # fewer ended episodes than adr_min_episodes: no decision, the count goes on
    env.on_scope_counters_synced()
    assert env.adr_level == 0.0 and env._adr_total.tolist() == [3.0, 2.0] and delta.tolist() == [0.0, 0.0]
    # 12 ended, 5 succeeded (42 %): a decision without widening, and a new count
    delta.copy_(torch.tensor([9.0, 3.0]))
    env.on_scope_counters_synced()
    assert env.adr_level == 0.0 and env._adr_total.tolist() == [0.0, 0.0]
    np.testing.assert_array_equal(rnd.density_scale, 1.0)
    # 10 ended, 6 succeeded: widen by a quarter; every world's material is re-drawn in the new ranges
    delta.copy_(torch.tensor([10.0, 6.0]))
    env.on_scope_counters_synced()
    assert env.adr_level == 0.25 and env.adr_widenings == 1
    (flo, fhi), (rlo, rhi), (dlo, dhi) = material_ranges(env.world.cfg, 0.25)
    assert ((rnd.friction_scale >= flo) & (rnd.friction_scale <= fhi)).all()
    assert ((rnd.density_scale >= dlo) & (rnd.density_scale <= dhi)).all()
    assert not np.allclose(rnd.density_scale, 1.0)
    # the solver steps the new masses: nominal mass x density scale
    np.testing.assert_allclose(_object_mass(env), nominal * rnd.density_scale, rtol=1e-5)
    friction = env.world.solver.mjw_model.geom_friction.numpy()[:, -1, 0]
    np.testing.assert_allclose(friction, env.world.cfg.friction * rnd.friction_scale, rtol=1e-5)
    _, _, _, extras = env.step(torch.zeros(4, env.num_actions))
    assert float(extras["log"]["adr_level"]) == 0.25
    # state dict (weights_only) round trip: level, widenings, counts and each world's material
    buf = io.BytesIO()
    torch.save(env.state_dict(), buf)
    buf.seek(0)
    saved = torch.load(buf, weights_only=True)
    want = (rnd.friction_scale.copy(), rnd.density_scale.copy(), _object_mass(env))
    delta.copy_(torch.tensor([10.0, 10.0]))
    env.on_scope_counters_synced()  # widen once more, then load the earlier state back
    assert env.adr_level == 0.5
    env.load_state_dict(saved)
    assert env.adr_level == 0.25 and env.adr_widenings == 1
    np.testing.assert_array_equal(rnd.friction_scale, want[0])
    np.testing.assert_array_equal(rnd.density_scale, want[1])
    np.testing.assert_allclose(_object_mass(env), want[2], rtol=1e-6)
    # a checkpoint of another world count fails with a message, before anything is loaded
    env.scopes.envelope.fill_(0.5)
    bad = {**saved, "adr": {**saved["adr"], "material": saved["adr"]["material"][:, :2]}}
    with pytest.raises(ValueError, match=r"ADR material has shape \(3, 2\).*\(3, 4\)"):
        env.load_state_dict(bad)
    assert float(env.scopes.envelope.numpy().max()) == 0.5 and env.adr_widenings == 1
    env.load_state_dict(saved)
    # the widening after a resume draws what the uninterrupted run drew (generator from seed, k)
    delta.copy_(torch.tensor([10.0, 10.0]))
    env.on_scope_counters_synced()
    first = rnd.density_scale.copy()
    env.load_state_dict(saved)
    delta.copy_(torch.tensor([10.0, 10.0]))
    env.on_scope_counters_synced()
    np.testing.assert_array_equal(rnd.density_scale, first)
    # the level stops at 1
    for _ in range(6):
        delta.copy_(torch.tensor([10.0, 10.0]))
        env.on_scope_counters_synced()
    assert env.adr_level == 1.0 and env.adr_widenings == 4


def test_adr_off_or_without_randomization_changes_nothing():
    corpus = Corpus((load_corpus().get("box_000"),))
    env = DexploreEnv(load_hand("inspire"), corpus, EnvConfig(world_count=2, device="cpu", adr=True),
                      SimConfig(world_count=1, substeps=2, iterations=8, ls_iterations=4, randomize=False))
    assert not env.adr_active and "adr" not in env.state_dict()
    _, _, _, extras = env.step(torch.zeros(2, env.num_actions))
    assert "adr_level" not in extras["log"]
    n_scope = len(env.scopes.delta_tensors())
    assert len(env.scope_counters()) == n_scope


def test_adr_decides_inside_a_training_run_and_logs_its_level(tmp_path):
    """Through the PPO runner: its once-per-iteration counter sync hands the episode counts to
    the env, which decides (min 1 episode) and starts counting again; the level is logged."""
    from dexplore.learn import OnPolicyRunner, PPOConfig, RunnerConfig

    corpus = Corpus((load_corpus().get("box_000"),))
    cfg = EnvConfig(world_count=4, device="cpu", adr=True, adr_step=0.5, adr_min_episodes=1)
    env = DexploreEnv(load_hand("inspire"), corpus, cfg, SIM)
    ppo = PPOConfig(num_steps_per_env=16, num_mini_batches=1, num_learning_epochs=1, actor_hidden_dims=(16,),
                    critic_hidden_dims=(16,))
    runner = OnPolicyRunner(env, ppo, tmp_path, RunnerConfig(progress_bar=False, tensorboard=False))
    m = runner.learn(num_iterations=2)
    runner.close()
    assert env._adr_delta.tolist() == [0.0, 0.0]  # folded in at the iteration's sync
    assert env._adr_total.tolist() == [0.0, 0.0]  # episodes ended (untrained: early terminations): decided
    assert m["env/adr_level"] == pytest.approx(env.adr_level) or env.adr_widenings > 0
    assert env.adr_level in (0.0, 0.5, 1.0) and env.adr_widenings == int(round(env.adr_level / 0.5))
