"""DexploreEnv on CPU (a few worlds): made, reset, stepped; zero-copy buffers; RSE scopes
adapt to where failures are; diverged worlds are reset and counted; state round-trips."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch
import warp as wp

import dexplore_kernels as dk

from dexplore.assets import load_hand
from dexplore.data.corpus import Corpus, load_corpus
from dexplore.env import DexploreEnv, EnvConfig, make, tasks
from dexplore.sim.config import SimConfig

SIM = SimConfig(world_count=1, substeps=2, iterations=8, ls_iterations=4, randomize=False)


def _small_corpus(names=("box_000", "cylinder_000")):
    c = load_corpus()
    return Corpus(tuple(c.get(n) for n in names))


@pytest.fixture(scope="module")
def env():
    return DexploreEnv(load_hand("inspire"), _small_corpus(), EnvConfig(world_count=3, device="cpu"), SIM)


def test_make_reset_step(env):
    obs = env.reset()
    assert obs.shape == (3, env.num_obs) and torch.isfinite(obs).all()
    assert env.num_actions == 12
    f0 = env.frame_tensor().clone()
    obs2, rew, done, extras = env.step(torch.zeros(3, env.num_actions))
    assert obs2.data_ptr() == obs.data_ptr()  # the same zero-copy buffer, overwritten in place
    assert rew.shape == (3,) and ((rew >= 0) & (rew <= 1.0 + 1e-5)).all()
    assert done.dtype == torch.bool and extras["time_outs"].shape == (3,)
    log = extras["log"]
    assert {"success_rate", "success_from_frame_0", "diverged_worlds", "start_from_cache",
            "Episode_Reward/hand_keypoints", "Episode_Termination/object_position"} <= set(log)
    alive = ~done
    assert (env.frame_tensor()[alive] == f0[alive] + 1).all()
    assert torch.isfinite(obs2).all()


def test_success_from_frame_0_counts_the_episodes_that_started_there(env):
    env.reset()
    assert torch.equal(wp.to_torch(env.start_frame), env.frame_tensor())  # each episode's start frame
    env.step(torch.zeros(3, env.num_actions))
    # three episodes end: two reach their end, one of those started at frame 5
    env._t_done.copy_(torch.tensor([1, 1, 1], dtype=torch.int32))
    env._t_time_out.copy_(torch.tensor([1, 0, 1], dtype=torch.int32))
    env._t_ended_start.copy_(torch.tensor([0, 0, 5], dtype=torch.int32))
    log = env._log()
    assert float(log["success_rate"]) == pytest.approx(2 / 3)
    assert float(log["success_from_frame_0"]) == pytest.approx(1 / 2)
    env._t_ended_start.copy_(torch.tensor([3, 4, 5], dtype=torch.int32))
    assert torch.isnan(env._log()["success_from_frame_0"])  # none started at frame 0


def test_scope_envelopes_follow_failures(env):
    """Every finished rollout through frame 5 of sequence 0 failed (by every criterion), none
    through frame 6, and half through frame 7: after one update the envelopes at 5 stay at
    kappa_init (N_fail / N_total = 1), at 6 drop to the floor, and at 7 sit at half of kappa_init
    (or the floor). (tests/test_env_scopes.py: failures by one criterion only.)"""
    visits, fails, rollouts = env.scope_counters()
    before = wp.to_torch(env.scopes.envelope).clone()
    rollouts[0, 5, 0] += 50.0
    rollouts[0, 5, 1:] += 50.0  # columns 2-6: the failed rollouts by each criterion
    rollouts[0, 6, 0] += 50.0
    rollouts[0, 7, 0] += 50.0
    rollouts[0, 7, 1:] += 25.0
    # where rollouts terminate (per-step counts) drives the start priorities
    visits[0, 5] += 50.0
    fails[0, 5, 1] += 50.0  # criterion II (object position) every time
    visits[0, 6] += 50.0
    env.on_scope_counters_synced()
    kappa = wp.to_torch(env.scopes.envelope)
    cfg = env.cfg
    k0, kmin = torch.tensor(cfg.kappa_init), torch.tensor(cfg.kappa_min)
    assert torch.allclose(kappa[0, 5], k0)
    assert torch.allclose(kappa[0, 6], kmin)
    assert torch.allclose(kappa[0, 7], torch.maximum(0.5 * k0, kmin))
    assert torch.equal(kappa[1], before[1])  # sequence 1 had too few finished rollouts: unchanged
    # prioritized starts: the always-failing frame ranks with the unexplored ones (ratio
    # (fails + 1) / (visits + 1) = 1), the never-failing frame far below
    w = wp.to_torch(env.scopes.weights)[0]
    assert float(w[5]) == pytest.approx(float(w[1:].max()), rel=1e-5)
    assert float(w[6]) < 0.2 * float(w[5])
    # frame 0 (where evaluation starts) also holds the first_frame_starts share
    assert float(w[0]) >= cfg.first_frame_starts
    assert float(w.sum()) == pytest.approx(1.0, rel=1e-5)


def test_surface_vectors_after_resets_match_a_full_query(env):
    """The step recomputes D only for the worlds it reset: every row must equal a full query."""
    env.reset()
    for _ in range(4):
        env.step(torch.rand(env.num_envs, env.num_actions) * 2 - 1)
        vec, dist = wp.zeros_like(env.surf_vec), wp.zeros_like(env.surf_dist)
        dk.surface_vectors(env.surf_points, env.obj_index, env.mesh_ids, env.obj_pose, env.world.object_scale,
                           env.cfg.surface_max_dist, vec, dist)
        np.testing.assert_array_equal(env.surf_vec.numpy(), vec.numpy())
        np.testing.assert_array_equal(env.surf_dist.numpy(), dist.numpy())


def test_d_is_queried_at_the_keypoints_and_every_hand_body(env):
    """D: the keypoints first (the mapping M addresses them in D too), then the joint frame of
    every contact body (palm included) that no zero-offset keypoint marks; each vector equals a
    brute-force NumPy closest point on the object's triangle mesh, and the observation's
    surf_vec block has one entry per point."""
    from scipy.spatial.transform import Rotation
    from test_kernels_surface import nearest_oracle

    from dexplore.env.hand_points import observation_layout

    hand, w = env.hand, env.world
    marked = {k.body for k in hand.tracked_keypoints if not any(k.offset)}
    bodies = [b for b in hand.contact_bodies if b not in marked]
    assert env.surface_point_names == [k.name for k in hand.keypoints] + bodies
    assert len(bodies) >= 12 and "index_proximal" in bodies and "thumb_proximal_base" in bodies
    assert ("palm" in bodies) == ("palm" not in marked)
    env.reset()
    env.step(torch.rand(env.num_envs, env.num_actions) * 2 - 1)
    K = len(hand.keypoints)
    pts, body_pose = env.surf_points.numpy(), w.body_pose.numpy()
    np.testing.assert_allclose(pts[:, :K], w.keypoints.numpy(), atol=1e-6)
    cols = [w.contact_body_names.index(b) for b in bodies]
    np.testing.assert_allclose(pts[:, K:], body_pose[:, cols, :3], atol=1e-6)
    vec, dist = env.surf_vec.numpy(), env.surf_dist.numpy()
    obj, scale, index = w.object_pose.numpy(), w.object_scale.numpy(), env.obj_index.numpy()
    checked = 0
    for i in range(env.num_envs):
        mesh = env.objects[index[i]].mesh
        verts, faces = np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces)
        R = Rotation.from_quat(obj[i, 3:])
        for p in range(pts.shape[1]):
            local = R.inv().apply(pts[i, p] - obj[i, :3]) / scale[i]
            v, d = nearest_oracle(local, verts, faces)
            if d * scale[i] >= env.cfg.surface_max_dist:
                continue
            np.testing.assert_allclose(dist[i, p], d * scale[i], atol=2e-5)
            np.testing.assert_allclose(vec[i, p], R.apply(v) * scale[i], atol=2e-5)
            checked += 1
    assert checked >= pts.shape[1]
    layout = observation_layout(hand, env.cfg.horizons)
    assert env.obs_layout == layout and env.num_obs == layout[-1][1] + layout[-1][2]
    assert dict((n, z) for n, _, z in layout)["surf_vec"] == 3 * pts.shape[1]


def test_main_observation_is_the_observation_kernels_row(env):
    """The main task's row is exactly build_observations' (bit for bit) and holds no strict-task
    block: the strict tracker's targets are appended only with task="strict"."""
    from dexplore.env.hand_points import observation_layout

    env.reset()
    env.step(torch.zeros(env.num_envs, env.num_actions))
    assert not env.strict and env.main_obs is env.obs and not any(n.startswith("strict") for n, _, _ in env.obs_layout)
    assert env.obs_layout == observation_layout(env.hand, env.cfg.horizons)
    w = env.world
    with wp.ScopedDevice("cpu"):
        again = wp.zeros(env.obs.shape, dtype=float)
        dk.build_observations(w.joint_q, w.joint_qd, env.prev_action, w.keypoints, env.root_pose, env.root_vel,
                              env.obj_pose, env.obj_vel, env.surf_vec, env.contact, env.seq, env.frame,
                              env.bank.arrays, env.kmap, env.horizons, again, heading_only=env.cfg.heading_only)
    np.testing.assert_array_equal(again.numpy(), env.obs.numpy())


def test_scope_counts_rollouts_in_the_step(env):
    """Rollouts that end inside the step are credited to the frames they visited."""
    env.reset()
    env.on_scope_counters_synced()  # fold what earlier tests left in the increments
    for _ in range(3):
        env.step(torch.zeros(env.num_envs, env.num_actions))
    _, _, rollouts = env.scope_counters()
    visits = env.scope_counters()[0]
    assert float(visits.sum()) == pytest.approx(3 * env.num_envs)
    assert float(rollouts[..., 1].sum()) <= float(rollouts[..., 0].sum())
    env.on_scope_counters_synced()
    assert float(env.scope_counters()[2].abs().sum()) == 0.0  # folded in


def test_scope_counts_decay_per_control_step(env):
    """The counts decay by scope_decay per scope_update_interval (24) control steps, so a fold
    after 3 steps decays them by 0.99 ** (3 / 24), one after 24 steps by exactly 0.99."""
    env.reset()
    env.on_scope_counters_synced()
    assert env.scopes.pending_steps == 0
    for steps in (3, 24):
        for _ in range(steps):
            env.step(torch.zeros(env.num_envs, env.num_actions))
        assert env.scopes.pending_steps == steps
        assert env.scopes.decay_factor() == pytest.approx(0.99 ** (steps / 24), rel=1e-12)
        before = env.scopes.visits.numpy() + env.scopes.visits_delta.numpy()
        assert before.sum() > 0
        env.on_scope_counters_synced()
        np.testing.assert_allclose(env.scopes.visits.numpy(), before * 0.99 ** (steps / 24), rtol=1e-5)
        assert env.scopes.pending_steps == 0
    assert env.scopes.state_dict()["pending_steps"] == 0


def test_diverged_world_is_reset_and_counted(env):
    env.reset()
    q = wp.to_torch(env.world.state.joint_q).view(3, -1)
    q[1, 0] = float("nan")
    _, _, done, extras = env.step(torch.zeros(3, env.num_actions))
    assert bool(done[1]) and float(extras["log"]["diverged_worlds"]) >= 1.0
    assert torch.isfinite(q).all()  # reset inside the step cleared it
    obs, _, _, _ = env.step(torch.zeros(3, env.num_actions))
    assert torch.isfinite(obs).all()


def test_state_dict_roundtrip_weights_only(env):
    sd = env.state_dict()
    buf = io.BytesIO()
    torch.save(sd, buf)
    buf.seek(0)
    loaded = torch.load(buf, weights_only=True)
    wp.to_torch(env.scopes.envelope).fill_(0.5)
    env.load_state_dict(loaded)
    assert torch.equal(wp.to_torch(env.scopes.envelope).cpu(), sd["scopes"]["kappa"])
    # scopes of an older layout (criteria I-IV only) fail with a message, and change nothing
    old = {**sd["scopes"], "kappa": sd["scopes"]["kappa"][..., :4].clone(), "criteria": ["keypoints"] * 4}
    with pytest.raises(ValueError, match=r"'kappa' have shape .*older dexplore"):
        env.scopes.load_state_dict(old)
    assert torch.equal(wp.to_torch(env.scopes.envelope).cpu(), sd["scopes"]["kappa"])
    # the start cache round-trips, the applied actions included
    valid, action = wp.to_torch(env.cache_valid), wp.to_torch(env.cache_action)
    try:
        valid[0, 3], action[0, 3] = 1, 0.5
        sd = env.state_dict()
        valid.zero_(), action.zero_()
        env.load_state_dict(sd)
        assert valid[0, 3] == 1 and torch.all(action[0, 3] == 0.5)
        # a checkpoint from before the cache kept applied actions: its slots are not used (they
        # would restart the action filter from zeros); the cache refills from rollouts
        old = {**sd, "cache": {k: v for k, v in sd["cache"].items() if k != "action"}}
        env.load_state_dict(old)
        assert int(valid.sum()) == 0 and int(sd["cache"]["valid"].sum()) >= 1  # the checkpoint is not modified
        # nor are those of a checkpoint from before the cache kept the palm twist (they would
        # restart a moving hand at rest)
        env.load_state_dict(sd)
        assert valid[0, 3] == 1
        env.load_state_dict({**sd, "cache": {k: v for k, v in sd["cache"].items() if k != "wristv"}})
        assert int(valid.sum()) == 0
    finally:
        valid.zero_(), action.zero_()


def test_evaluation_reset_starts_every_world_at_frame_zero(env):
    obs = env.reset_for_evaluation(np.array([0, 1, 0]))
    assert env.frame_tensor().tolist() == [0, 0, 0]
    assert torch.isfinite(obs).all()
    # the palm starts at the reference root pose of frame 0
    pose = env.world.torch_views()["wrist_pose"].numpy()
    np.testing.assert_allclose(pose[:, :3], env.bank.root_pose[[0, 1, 0], 0, :3], atol=1e-4)
    env.auto_reset = True
    env.enabled.assign(np.ones(5, np.int32))


def test_norse_envelopes_stay_fixed():
    e = DexploreEnv(load_hand("inspire"), _small_corpus(("box_000",)), EnvConfig(world_count=2, device="cpu", rse=False),
                    SIM)
    visits, fails, rollouts = e.scope_counters()
    visits[0, 3] += 100.0
    rollouts[0, 3, 0] += 100.0
    e.on_scope_counters_synced()
    kappa = wp.to_torch(e.scopes.envelope)
    assert torch.allclose(kappa[0, 3], torch.tensor(e.cfg.kappa_fixed))
    # uniform start frames (frame 0 plus its first_frame_starts share), whatever the counts
    w = wp.to_torch(e.scopes.weights)[0]
    n_valid = int(e.bank.lengths[0]) - 1
    share = e.cfg.first_frame_starts
    assert torch.allclose(w[1:n_valid], torch.tensor((1 - share) / n_valid))
    assert float(w[0]) == pytest.approx(share + (1 - share) / n_valid, rel=1e-5)


def test_bad_world_sequences():
    with pytest.raises(ValueError, match="world_sequences"):
        DexploreEnv(load_hand("inspire"), _small_corpus(("box_000",)), EnvConfig(world_count=2, device="cpu"), SIM,
                    world_sequences=np.array([0, 3]))


@pytest.mark.parametrize("name", tasks())
def test_every_registered_task_makes_resets_steps(name):
    c = _small_corpus(("box_000",))
    e = make(name, corpus=c, sim_overrides=dict(substeps=2, iterations=8, ls_iterations=4), world_count=2,
             device="cpu")
    obs = e.reset()
    obs, rew, done, extras = e.step(torch.zeros(2, e.num_actions))
    assert obs.shape == (2, e.num_obs) and torch.isfinite(obs).all() and torch.isfinite(rew).all()


def test_starts_use_cached_states_and_fall_back_to_approach_frames(env):
    """Force every reset to draw frame f (through the start CDF): with a cached state at f the
    world starts from it (cache_probability 0.8 does not apply: f is not an approach frame);
    without one it falls back to the last approach frame before f with the palm initialization."""
    s = 0
    bank = env.bank
    f = int(np.flatnonzero(bank.startable[s] == 0)[5])  # a manipulation-phase frame
    approach = int(np.flatnonzero(bank.startable[s, :f])[-1])
    cdf = wp.to_torch(env.scopes.cdf)
    saved = cdf.clone()
    try:
        cdf[:] = 1.0
        cdf[s, :f] = 0.0
        valid = wp.to_torch(env.cache_valid)
        valid.zero_()
        env.world.torch_views()  # warm
        env.reset()
        on_s = (env.seq.numpy() == s)
        assert on_s.any()
        assert (env.frame.numpy()[on_s] == approach).all()
        pose = env.world.torch_views()["wrist_pose"].numpy()[on_s]
        np.testing.assert_allclose(pose[:, :3], np.broadcast_to(bank.root_pose[s, approach, :3], pose[:, :3].shape),
                                   atol=1e-4)
        # now cache a state at f: a palm 2 cm above the reference palm
        cached = bank.root_pose[s, f].copy()
        cached[2] += 0.02
        wp.to_torch(env.cache_wrist)[s, f] = torch.as_tensor(cached)
        wp.to_torch(env.cache_obj)[s, f] = torch.as_tensor(bank.obj_pose[s, f])
        wp.to_torch(env.cache_fq)[s, f] = wp.to_torch(env.default_fq)
        valid[s, f] = 1
        # recorded by a world whose object had another (randomized) scale: not usable here
        wp.to_torch(env.cache_scale)[s, f] = 0.9
        env.reset()
        on_s = (env.seq.numpy() == s)
        assert (env.frame.numpy()[on_s] == approach).all()
        assert (env.from_cache.numpy()[on_s] == 0).all()
        # the palm-initialized start's previous action is the one that holds its pose
        (off, size), = [(o, k) for name, o, k in env.obs_layout if name == "prev_action"]
        hold = env.world.torch_views()["actions"].numpy()[on_s]
        np.testing.assert_allclose(env.prev_action.numpy()[on_s], hold)
        wp.to_torch(env.cache_scale)[s, f] = 1.0  # randomization is off in this env: scale 1
        # the action the cached rollout applied at f: a cached start continues its action filter
        applied = np.linspace(-0.9, 0.8, env.num_actions).astype(np.float32)
        wp.to_torch(env.cache_action)[s, f] = torch.as_tensor(applied)
        obs = env.reset().numpy()
        on_s = (env.seq.numpy() == s)
        assert (env.frame.numpy()[on_s] == f).all()
        assert (env.from_cache.numpy()[on_s] == 1).all()
        pose = env.world.torch_views()["wrist_pose"].numpy()[on_s]
        np.testing.assert_allclose(pose[:, :3], np.broadcast_to(cached[:3], pose[:, :3].shape), atol=1e-4)
        np.testing.assert_allclose(env.prev_action.numpy()[on_s], np.broadcast_to(applied, (on_s.sum(), size)))
        np.testing.assert_allclose(obs[on_s, off:off + size], np.broadcast_to(applied, (on_s.sum(), size)))
        # worlds on other sequences (no cached state there) hold their pose
        others = ~on_s & (env.from_cache.numpy() == 0)
        np.testing.assert_allclose(env.prev_action.numpy()[others], env.world.torch_views()["actions"].numpy()[others])
    finally:
        cdf.copy_(saved)
        wp.to_torch(env.cache_valid).zero_()


def _cache_inputs(n, J):
    rng = np.random.default_rng(3)
    return dict(wrist=rng.normal(size=(n, 7)).astype(np.float32), wristv=rng.normal(size=(n, 6)).astype(np.float32),
                fq=rng.normal(size=(n, J)).astype(np.float32),
                fqd=rng.normal(size=(n, J)).astype(np.float32), obj=rng.normal(size=(n, 7)).astype(np.float32),
                objv=rng.normal(size=(n, 6)).astype(np.float32))


def test_start_cache_keeps_one_slot_per_object_scale_bin():
    """Worlds of different (randomized) object scales cache the same (sequence, frame) in their
    own slots, row seq * bins + bin, and reset from their own slot; a world whose scale does not
    match its slot's recording falls back to the last approach frame (NumPy oracle)."""
    from dexplore.env import step_kernels as sk

    S, F, J, bins, n = 2, 5, 3, 2, 5
    seq = np.array([1, 1, 0, 1, 1], np.int32)
    frame = np.array([2, 2, 1, 3, 2], np.int32)
    scale_bin = np.array([0, 1, 0, 1, 0], np.int32)
    scale = np.array([0.6, 0.9, 0.6, 0.9, 0.6], np.float32)
    done = np.array([0, 0, 0, 1, 0], np.int32)
    errors = np.full((n, 5), 0.001, np.float32)
    errors[2, 1] = 0.5  # world 2 tracks badly: not cached
    x = _cache_inputs(n, J)
    dev = "cpu"
    i32 = lambda a: wp.array(np.asarray(a, np.int32), dtype=wp.int32, device=dev)
    f32 = lambda a: wp.array(np.asarray(a, np.float32), dtype=float, device=dev)
    zeros = lambda *shape, dtype=float: wp.zeros(shape, dtype=dtype, device=dev)
    C = S * bins
    claim, valid, c_scale = zeros(C, F, dtype=wp.int32), zeros(C, F, dtype=wp.int32), zeros(C, F)
    c_wrist, c_obj, c_objv, c_fq, c_fqd = zeros(C, F, 7), zeros(C, F, 7), zeros(C, F, 6), zeros(C, F, J), zeros(C, F, J)
    c_wristv = zeros(C, F, 6)
    A = 4
    applied = np.random.default_rng(5).uniform(-1, 1, (n, A)).astype(np.float32)
    c_action = zeros(C, F, A)
    envelope = f32(np.full((S, F, 5), 1.0))
    wp.launch(sk.cache_good_states, dim=n, device=dev, inputs=[
        i32(done), i32(seq), i32(frame), f32(errors), envelope, 0.5, f32([1.0] * 4), f32(x["wrist"]), f32(x["wristv"]),
        f32(x["fq"]), f32(x["fqd"]), f32(x["obj"]), f32(x["objv"]), f32(scale), i32(scale_bin), bins, f32(applied)],
        outputs=[claim, valid, c_scale, c_wrist, c_wristv, c_fq, c_fqd, c_obj, c_objv, c_action])
    v = valid.numpy()
    expect = np.zeros((C, F), np.int32)
    expect[1 * bins + 0, 2] = 1  # worlds 0 and 4 (bin 0): one of them, whole
    expect[1 * bins + 1, 2] = 1  # world 1 (bin 1); world 3 is done, world 2 tracks badly
    np.testing.assert_array_equal(v, expect)
    np.testing.assert_allclose(c_wrist.numpy()[3, 2], x["wrist"][1])
    np.testing.assert_allclose(c_fq.numpy()[3, 2], x["fq"][1])
    for name, arr in (("wristv", c_wristv), ("fqd", c_fqd), ("objv", c_objv)):  # every velocity, same world
        np.testing.assert_allclose(arr.numpy()[3, 2], x[name][1])
    np.testing.assert_allclose(c_scale.numpy()[3, 2], 0.9)
    winner = [w for w in (0, 4) if np.allclose(c_wrist.numpy()[2, 2], x["wrist"][w])]
    assert len(winner) == 1 and np.allclose(c_obj.numpy()[2, 2], x["obj"][winner[0]])
    np.testing.assert_allclose(c_action.numpy()[3, 2], applied[1])  # the applied action, same world
    np.testing.assert_allclose(c_action.numpy()[2, 2], applied[winner[0]])
    # resets: frames 0-1 are approach frames, 2-4 manipulation frames
    startable = np.zeros((S, F), np.int32)
    startable[:, :2] = 1
    r_seq = np.array([1, 1, 1], np.int32)
    r_frame = np.array([3, 4, 3], np.int32)
    r_bin = np.array([1, 0, 0], np.int32)
    r_scale = np.array([0.9, 0.6, 0.7], np.float32)  # world 2: bin 0 but not slot 2's scale
    m = 3
    ref_root, ref_obj = np.random.default_rng(4).normal(size=(2, S, F, 7)).astype(np.float32)
    outs = [zeros(m, dtype=wp.int32), zeros(m, dtype=wp.int32), zeros(m, 7), zeros(m, J), zeros(m, J),
            zeros(m, 7), zeros(m, 6), zeros(m, dtype=wp.int32), zeros(m, dtype=wp.int32), zeros(m, A)]
    r_wristv = wp.full((m, 6), 7.0, dtype=float, device=dev)
    outs[0] = i32(r_frame)
    wp.launch(sk.resolve_start_states, dim=m, device=dev, inputs=[
        i32([1, 1, 1]), i32(r_seq), f32([0.0] * m), 0.8, 1, i32(startable), valid, f32(ref_root), f32(ref_obj),
        f32([0.0] * J), f32(r_scale), f32([0.0] * m), i32(r_bin), bins, c_scale, c_wrist, c_wristv, c_fq, c_fqd, c_obj,
        c_objv, c_action], outputs=outs[:3] + [r_wristv] + outs[3:])
    fr, _, r_wrist, r_fq = (o.numpy() for o in outs[:4])
    np.testing.assert_array_equal(fr, [2, 2, 1])
    np.testing.assert_allclose(r_wrist[0], x["wrist"][1])  # bin 1's slot
    np.testing.assert_allclose(r_wrist[1], x["wrist"][winner[0]])  # bin 0's slot
    np.testing.assert_allclose(r_wrist[2], ref_root[1, 1])  # scale mismatch: palm init at frame 1
    np.testing.assert_allclose(r_fq[2], 0.0)
    np.testing.assert_allclose(r_wristv.numpy()[0], x["wristv"][1])  # a cached start moves as it was recorded
    np.testing.assert_allclose(r_wristv.numpy()[1], x["wristv"][winner[0]])
    np.testing.assert_allclose(r_wristv.numpy()[2], 0.0)  # the palm initialization starts at rest
    np.testing.assert_array_equal(outs[7].numpy(), [1, 1, 0])  # from_cache
    np.testing.assert_array_equal(outs[8].numpy(), fr)  # start_frame: the frame each episode starts at
    r_action = outs[9].numpy()
    np.testing.assert_allclose(r_action[0], applied[1])  # cached starts carry the slot's applied action
    np.testing.assert_allclose(r_action[1], applied[winner[0]])
    np.testing.assert_allclose(r_action[2], 0.0)  # the palm initialization leaves it alone
    # after_reset: the previous action of a cached start is that action, else the hold action
    hold = np.full((m, A), 0.25, np.float32)
    prev_a, prev_qd = zeros(m, A), zeros(m, J)
    wp.launch(sk.after_reset, dim=m, device=dev, inputs=[i32([1, 1, 1]), f32(hold), f32(np.ones((m, J))), outs[7],
              outs[9]], outputs=[prev_a, prev_qd])
    np.testing.assert_allclose(prev_a.numpy(), np.stack([applied[1], applied[winner[0]], hold[2]]))
    np.testing.assert_allclose(prev_qd.numpy(), 1.0)


def test_default_envelopes_start_no_wider_than_evaluation_limits():
    """Where evaluation judges an error (fingertips, object position, object rotation), no
    default envelope, with or without RSE, lets training pass what evaluation fails."""
    from dexplore.eval.metrics import SuccessCriteria

    cfg, crit = EnvConfig(), SuccessCriteria()
    limits = (crit.max_finger_err, crit.max_translation_err, crit.max_rotation_err)
    for name in ("kappa_init", "kappa_fixed"):
        kappa = getattr(cfg, name)
        assert all(k <= lim for k, lim in zip(kappa[:3], limits)), (name, kappa[:3], limits)
    assert cfg.kappa_init[0] == pytest.approx(crit.max_finger_err)


def test_smooth_actions_kernel_matches_numpy():
    from dexplore.env import step_kernels as sk

    rng = np.random.default_rng(3)
    raw, prev = rng.uniform(-1, 1, (4, 7)).astype(np.float32), rng.uniform(-1, 1, (4, 7)).astype(np.float32)
    for alpha in (0.3, 1.0):
        out = wp.zeros((4, 7), dtype=float, device="cpu")
        wp.launch(sk.smooth_actions, dim=(4, 7), inputs=[wp.array(raw, device="cpu"), wp.array(prev, device="cpu"),
                  alpha], outputs=[out], device="cpu")
        want = raw if alpha == 1.0 else alpha * raw + (1 - alpha) * prev
        np.testing.assert_allclose(out.numpy(), want, rtol=1e-6, atol=1e-7)
    # alpha 1 ignores the previous action entirely, even a non-finite one
    out = wp.zeros((4, 7), dtype=float, device="cpu")
    wp.launch(sk.smooth_actions, dim=(4, 7), inputs=[wp.array(raw, device="cpu"),
              wp.array(np.full_like(prev, np.nan), device="cpu"), 1.0], outputs=[out], device="cpu")
    np.testing.assert_array_equal(out.numpy(), raw)


def test_action_smoothing_applies_a_moving_average_of_the_policy_actions():
    cfg = EnvConfig(world_count=2, device="cpu", action_smoothing=0.25)
    e = DexploreEnv(load_hand("inspire"), _small_corpus(("box_000",)), cfg, SIM)
    e.reset_for_evaluation(np.array([0, 0]))  # no resets inside the step
    applied = e.world.torch_views()["actions"]
    hold = applied.clone()  # the reset wrote the action that holds the start pose
    a1 = torch.full((2, e.num_actions), 0.8)
    e.step(a1)
    torch.testing.assert_close(applied, 0.25 * a1 + 0.75 * hold)
    prev = applied.clone()
    a2 = -a1
    e.step(a2)
    torch.testing.assert_close(applied, 0.25 * a2 + 0.75 * prev)
    # the policy observes the applied action, not the one it gave
    (off, size), = [(o, k) for name, o, k in e.obs_layout if name == "prev_action"]
    torch.testing.assert_close(e._t_obs[:, off:off + size], applied)
    with pytest.raises(Exception, match="action_smoothing"):
        EnvConfig(action_smoothing=0.0).validate()


def test_kinematic_weight_floor_reaches_the_reward():
    """RSE with a kinematic weight floor of 1 rewards the hand as --no-rse does (uniform weight),
    step for step from the same start; the paper's weight (floor 0) is more lenient where the
    human's hand is within dist_scale of the object."""
    hand, corpus = load_hand("inspire"), _small_corpus(("box_000",))
    envs = {name: DexploreEnv(hand, corpus, EnvConfig(world_count=1, device="cpu", **kw), SIM)
            for name, kw in (("paper", {}), ("floor1", {"kinematic_weight_floor": 1.0}), ("norse", {"rse": False}))}
    a = torch.zeros((1, envs["paper"].num_actions))
    terms = {}
    for name, e in envs.items():
        e.reset_for_evaluation(np.array([0]))
        rows = []
        for _ in range(3):
            e.step(a)
            rows.append(e._t_terms.clone())
        terms[name] = torch.cat(rows)
    i_kp = list(dk.REWARD_TERMS).index("hand_keypoints")
    torch.testing.assert_close(terms["floor1"], terms["norse"])
    assert torch.all(terms["paper"][:, i_kp] > terms["floor1"][:, i_kp])
    with pytest.raises(Exception, match="kinematic_weight_floor"):
        EnvConfig(kinematic_weight_floor=1.5).validate()


def test_cached_start_restores_every_velocity(env):
    """A state the start cache records in a real step (wrist, fingers and object moving) comes
    back whole when a reset starts from it: every DoF's joint_qd and the bodies' body_qd."""
    s, bank, w = 0, env.bank, env.world
    L, n = w.layout, env.num_envs
    manip = np.flatnonzero(bank.startable[s] == 0)
    f = int(manip[(manip > 0) & (bank.startable[s, manip - 1] == 0)][3])  # f - 1 is not an approach frame
    cdf, envelope = wp.to_torch(env.scopes.cdf), wp.to_torch(env.scopes.envelope)
    kappa, valid = wp.to_torch(env.kappa_cache), wp.to_torch(env.cache_valid)
    saved = cdf.clone(), envelope.clone(), kappa.clone()
    try:
        # every world on sequence s starts at f - 1 from a slot holding the reference palm pose
        valid.zero_()
        wp.to_torch(env.cache_wrist)[s, f - 1] = torch.as_tensor(bank.root_pose[s, f - 1])
        wp.to_torch(env.cache_obj)[s, f - 1] = torch.as_tensor(bank.obj_pose[s, f - 1])
        wp.to_torch(env.cache_fq)[s, f - 1] = wp.to_torch(env.default_fq)
        wp.to_torch(env.cache_scale)[s, f - 1] = 1.0
        valid[s, f - 1] = 1
        cdf[:] = 1.0
        cdf[s, :f - 1] = 0.0
        env.reset()
        on_s = env.seq.numpy() == s
        assert on_s.any() and (env.frame.numpy()[on_s] == f - 1).all()
        # wide envelopes and cache bounds: the step caches every live world's state at f
        envelope.fill_(1.0e3), kappa.fill_(1.0e3)
        a = torch.zeros(n, env.num_actions)
        a[:, 0:3], a[:, 3:6], a[:, 6:] = 0.6, -0.4, 0.7
        env.step(a)
        assert (env.frame.numpy()[on_s] == f).all() and valid[s, f] == 1
        qd = w.state.joint_qd.numpy().reshape(n, -1).copy()
        bqd = w.state.body_qd.numpy().reshape(n, L.bodies_per_world, 6).copy()
        winner = [i for i in np.flatnonzero(on_s) if np.allclose(env.cache_fq.numpy()[s, f], w.joint_q.numpy()[i])]
        assert winner, "the slot holds a world on sequence s"
        i = winner[0]
        wrist = slice(L.wrist_q, L.wrist_q + 6)
        assert np.abs(qd[i, wrist]).max() > 0.05 and np.abs(qd[i, L.finger_q]).max() > 0.05  # it moves
        cdf[s, :f] = 0.0  # now every world on s starts at f, a manipulation frame: from the cache
        env.reset()
        on_s = env.seq.numpy() == s
        assert (env.frame.numpy()[on_s] == f).all() and (env.from_cache.numpy()[on_s] == 1).all()
        qd2 = w.state.joint_qd.numpy().reshape(n, -1)
        bqd2 = w.state.body_qd.numpy().reshape(n, L.bodies_per_world, 6)
        for j in np.flatnonzero(on_s):
            np.testing.assert_allclose(qd2[j, wrist], qd[i, wrist], atol=1e-4, rtol=1e-4)
            np.testing.assert_allclose(qd2[j, L.finger_q], qd[i, L.finger_q], atol=1e-4, rtol=1e-4)
            np.testing.assert_allclose(qd2[j, L.object_dof:L.object_dof + 6], qd[i, L.object_dof:L.object_dof + 6],
                                       atol=1e-4, rtol=1e-4)
            for b in (L.root_body, L.object_body):
                np.testing.assert_allclose(bqd2[j, b], bqd[i, b], atol=1e-4, rtol=1e-4)
    finally:
        for dst, src in zip((cdf, envelope, kappa), saved):
            dst.copy_(src)
        valid.zero_()
