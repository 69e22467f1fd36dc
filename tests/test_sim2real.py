"""Sim-to-real randomization options: the kernels against NumPy, each option's effect in the
env and the world (hand-computed), and off = the arrays and draws of the step without them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import warp as wp

from dexplore.env import EnvConfigError
from dexplore.env import sim2real_kernels as s2r
from dexplore.env.sim2real import draw_latency, obs_noise_std
from dexplore.sim.randomize import sample_drive_scales, scale_hand_drives
from dexplore.sim.config import SimConfig, SimConfigError


def test_delay_kernel_hands_the_world_the_action_latency_steps_old():
    n, c, most = 3, 4, 2
    latency = wp.array(np.array([0, 1, 2], np.int32), dtype=wp.int32, device="cpu")
    hist = wp.zeros((n, most + 1, c), dtype=float, device="cpu")
    start = np.random.default_rng(0).uniform(-1, 1, (n, c)).astype(np.float32)
    wp.launch(s2r.fill_history, dim=(n, c), inputs=[wp.array(np.ones(n, np.int32), dtype=wp.int32, device="cpu"),
              wp.array(start, dtype=float, device="cpu")], outputs=[hist], device="cpu")
    out = wp.zeros((n, c), dtype=float, device="cpu")
    seq = np.random.default_rng(1).uniform(-1, 1, (6, n, c)).astype(np.float32)
    for t in range(6):
        wp.launch(s2r.delay_actions, dim=(n, c), inputs=[wp.array(seq[t], dtype=float, device="cpu"), latency],
                  outputs=[hist, out], device="cpu")
        for w, d in enumerate([0, 1, 2]):
            want = seq[t - d, w] if t - d >= 0 else start[w]
            np.testing.assert_array_equal(out.numpy()[w], want)


def test_noise_kernel_adds_std_times_a_standard_normal_per_column():
    n, o = 4000, 5
    std = np.array([0.0, 0.01, 0.5, 0.0, 2.0], np.float32)
    base = np.random.default_rng(2).normal(size=(n, o)).astype(np.float32)

    def noisy(s, counter=0):
        obs = wp.array(base, dtype=float, device="cpu")
        wp.launch(s2r.add_obs_noise, dim=(n, o), inputs=[wp.array(s, dtype=float, device="cpu"),
                  wp.array([counter], dtype=wp.int32, device="cpu"), 7], outputs=[obs], device="cpu")
        return obs.numpy() - base

    d = noisy(std)
    assert np.all(d[:, [0, 3]] == 0.0)
    z = d[:, [1, 2, 4]] / std[[1, 2, 4]]
    assert np.all(np.abs(z.mean(0)) < 0.08) and np.all(np.abs(z.std(0) - 1.0) < 0.05)
    np.testing.assert_allclose(noisy(2 * std), 2 * d, rtol=1e-3, atol=1e-5)  # the same draws, scaled
    assert np.abs(noisy(std, counter=1) - d).max() > 0.1  # the counter gives new draws
    counter = wp.zeros(1, dtype=wp.int32, device="cpu")
    wp.launch(s2r.advance_counter, dim=1, inputs=[counter], device="cpu")
    assert counter.numpy()[0] == 1


def test_noise_std_per_block_and_latency_draws():
    layout = [("joint_pos", 0, 2), ("joint_vel", 2, 2), ("goal0/kp_delta", 4, 3), ("goal1/kp_delta", 7, 3)]
    std = obs_noise_std(layout, ("joint_pos=0.01", "kp_delta=0.005"))
    np.testing.assert_array_equal(std, np.float32([0.01, 0.01, 0, 0] + [0.005] * 6))
    assert obs_noise_std(layout, ("goal1/kp_delta=1",))[4:].tolist() == [0, 0, 0, 1, 1, 1]
    with pytest.raises(EnvConfigError, match="no observation block 'jont_pos'"):
        obs_noise_std(layout, ("jont_pos=0.01",))
    assert np.all(draw_latency(5, 0, 3) == 0)
    lat = draw_latency(600, 2, 3)
    assert set(lat.tolist()) == {0, 1, 2} and np.array_equal(lat, draw_latency(600, 2, 3))


def test_drive_scales_off_draws_nothing_and_scale_the_hand_dofs_only():
    g, e = sample_drive_scales(SimConfig(world_count=3))
    assert np.all(g == 1) and np.all(e == 1)
    g, e = sample_drive_scales(SimConfig(world_count=400, pd_gain_scale=(0.5, 2.0), effort_limit_scale=(0.8, 1.0)))
    assert 0.5 <= g.min() < 0.6 and 1.9 < g.max() <= 2.0 and 0.8 <= e.min() and e.max() <= 1.0
    ke, kd, eff = np.arange(10.0), np.arange(10.0) + 1, np.full(10, 3.0)
    scale_hand_drives(ke, kd, eff, np.array([0, 2, 3]), 5, np.array([2.0, 0.5]), np.array([1.0, 0.1]))
    np.testing.assert_allclose(ke, [0, 1, 4, 6, 4, 2.5, 6, 3.5, 4, 9])
    np.testing.assert_allclose(kd, [2, 2, 6, 8, 5, 3, 7, 4, 4.5, 10])
    np.testing.assert_allclose(eff, [3, 3, 3, 3, 3, 0.3, 3, 0.3, 0.3, 3])
    with pytest.raises(SimConfigError, match="pd_gain_scale must be a range"):
        SimConfig(world_count=1, pd_gain_scale=(2.0, 1.0)).validate()


@pytest.fixture(scope="module")
def envs():
    from deploy_helpers import tiny_config

    from dexplore.assets import load_hand
    from dexplore.data.corpus import load_run_corpus
    from dexplore.env import DexploreEnv

    cfg = tiny_config(world_count=4)
    hand = load_hand(cfg.env.hand)
    corpus = load_run_corpus(cfg.corpus, cfg.references).subset(cfg.split, cfg.max_sequences)

    def make(**env):
        return DexploreEnv(hand, corpus, dataclasses.replace(cfg.env, **env), cfg.sim)

    return make


@pytest.fixture(scope="module")
def plain_env(envs):
    return envs()


def test_env_options_have_their_effect_and_off_is_the_old_step(envs, plain_env):
    import torch

    plain = plain_env
    assert plain.applied is plain.world.actions and not plain.obs_noise_on  # off: no extra array, no kernel
    noisy = envs(obs_noise=("joint_pos=0.02",), action_latency=2)
    cols = [i for n, s, k in noisy.obs_layout if n == "joint_pos" for i in range(s, s + k)]
    d = (noisy._t_obs - plain._t_obs).numpy()  # the same resets: only the noise differs
    others = np.setdiff1d(np.arange(d.shape[1]), cols)
    assert np.all(d[:, others] == 0.0) and 0.005 < np.abs(d[:, cols]).mean() < 0.05
    gen = torch.Generator().manual_seed(0)
    applied = []
    lat = noisy.latency_np
    assert lat.max() <= 2
    start = torch.from_numpy(noisy.prev_action.numpy()).clone()
    for t in range(4):
        noisy.step(torch.rand(4, noisy.num_actions, generator=gen) * 2 - 1)
        applied.append(wp.to_torch(noisy.applied).clone())
        sent = wp.to_torch(noisy.world.actions)
        done = noisy._t_done.numpy()
        assert not done.any()  # 4 steps from fresh starts: no reset mixes in a start action
        for w in range(4):
            want = applied[t - lat[w]][w] if t - lat[w] >= 0 else start[w]
            torch.testing.assert_close(sent[w], want, atol=0, rtol=0)


def test_world_drive_scales_reach_the_solver(plain_env):
    from dexplore.sim import HandObjectWorld

    plain = plain_env.world  # every world of it has the hand's own gains
    cfg = dataclasses.replace(plain.cfg, world_count=2, pd_gain_scale=(0.5, 2.0), effort_limit_scale=(0.5, 1.0))
    scaled = HandObjectWorld.build(plain_env.hand, plain_env.objects[:1], np.zeros(2, int), cfg)
    g, e = scaled.drive_scale
    assert np.all(plain.drive_scale[0] == 1) and not np.allclose(g, 1)
    gain0 = plain.solver.mjw_model.actuator_gainprm.numpy()[..., 0]
    gain1 = scaled.solver.mjw_model.actuator_gainprm.numpy()[..., 0]
    bias0 = plain.solver.mjw_model.actuator_biasprm.numpy()[..., 2]  # -kd of a position actuator
    bias1 = scaled.solver.mjw_model.actuator_biasprm.numpy()[..., 2]
    nworld = gain1.shape[0]
    assert nworld == 2 and g[0] != g[1]  # one row per world
    for w in range(2):
        np.testing.assert_allclose(gain1[w], gain0[0] * g[w], rtol=1e-5)
        np.testing.assert_allclose(bias1[w], bias0[0] * g[w], rtol=1e-5)
    f0 = plain.solver.mjw_model.jnt_actfrcrange.numpy()
    f1 = scaled.solver.mjw_model.jnt_actfrcrange.numpy()
    limited = np.abs(f0[0, :, 1]) < 1e5
    assert limited.any()  # the Inspire's fingers have torque limits
    for w in range(2):
        np.testing.assert_allclose(f1[w, limited], f0[0, limited] * e[w], rtol=1e-5)
