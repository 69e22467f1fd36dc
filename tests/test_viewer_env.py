"""The env-aware viewer path on a real DexploreEnv (Inspire, 2 CPU worlds on box_000):
EnvRecorder read-outs against the env's own arrays, LiveViewer.on_step as a runner step hook,
the runner's hook contract, checkpoint mode of dexplore-view on a 1-iteration run, and the
--corpus robot placement. The real-browser test of this path is in test_viewer.py."""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest
import torch

from test_learn_toy_env import PointEnv
from test_viewer import free_port, port_open


@pytest.fixture(scope="module")
def env():
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from dexplore.assets import load_hand
    from dexplore.data.corpus import Corpus, load_corpus
    from dexplore.env import DexploreEnv, EnvConfig
    from dexplore.sim.config import SimConfig

    cfg = EnvConfig(hand="inspire", world_count=2, device="cpu", seed=0)
    return DexploreEnv(load_hand("inspire"), Corpus((load_corpus().get("box_000"),)), cfg,
                       SimConfig(world_count=2, substeps=4, iterations=10, ls_iterations=5, randomize=False))


def test_env_recorder_reads_ghost_scopes_rewards(env):
    from dexplore.env.scopes import SCOPE_CRITERIA as SCOPE_NAMES
    from dexplore.viewer.env_recorder import EnvRecorder
    from dexplore.viewer.scene import envelope_anchor

    env.reset()
    rec = EnvRecorder(env, [1])
    seqs, frames, terms = [], [], []
    for _ in range(3):
        env.step(torch.zeros(env.num_envs, env.num_actions))
        rec.record()
        seqs.append(int(env.seq.numpy()[1]))
        frames.append(int(env.frame.numpy()[1]))
        terms.append(env.reward_terms.numpy()[1].copy())
    (r,) = rec.rollouts()
    s, f = np.array(seqs), np.array(frames)
    # oracle: the bank's host arrays and the whole envelope array, indexed here
    np.testing.assert_array_equal(r.ref_keypoints, env.bank.keypoints[s, f])
    np.testing.assert_array_equal(r.ref_object_pose, env.bank.obj_pose[s, f])
    np.testing.assert_array_equal(r.scope_envelopes, env.scopes.envelope.numpy()[s, f])
    np.testing.assert_array_equal(r.reward_terms, np.stack(terms))
    np.testing.assert_allclose(r.object_pose[-1], env.world.object_pose.numpy()[1])
    assert r.scope_names == SCOPE_NAMES and r.sequence_name == "box_000" and r.world_index == 1
    # the scene draws the length envelopes where they belong, rotations as text only
    assert [envelope_anchor(n) for n in SCOPE_NAMES] == ["fingertips", "object", None, None, None]


def test_runner_step_hook_sees_every_step():
    from dexplore.learn import OnPolicyRunner, PPOConfig, RunnerConfig

    cfg = PPOConfig(num_steps_per_env=4, num_mini_batches=2, num_learning_epochs=1, actor_hidden_dims=(8,),
                    critic_hidden_dims=(8,))
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        penv = PointEnv(4)
        r = OnPolicyRunner(penv, cfg, d, RunnerConfig(save_interval=1000, progress_bar=False, tensorboard=False))
        calls = []
        # the hook runs after the step: the env's step counter t has already advanced
        r.add_step_hook(lambda e, i: calls.append((i, int(e.t[0]))))
        r.learn(num_iterations=2)
    assert [i for i, _ in calls] == list(range(8))            # 2 iterations x 4 steps, in order
    assert calls[0][1] >= 1


def test_live_on_step_records_every_kth_step(env):
    from dexplore.viewer.live import LiveViewer

    env.reset()
    port = free_port()
    live = LiveViewer(env, port=port, worlds=2, every=2, publish_hz=20.0)
    try:
        for i in range(5):                                  # steps 0, 2, 4 are recorded
            env.step(torch.zeros(env.num_envs, env.num_actions))
            live.on_step(env, i)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not (live.viewer.rollouts and live.viewer.rollouts[0].frame_count == 3):
            time.sleep(0.05)
        rs = live.viewer.rollouts
        assert live.recorded_steps == 3 and [r.frame_count for r in rs] == [3, 3]
        assert [r.world_index for r in rs] == [0, 1]
        assert rs[0].scope_names and rs[0].reward_names and rs[0].geometry is not None
    finally:
        live.close()
    assert not port_open(port)


def test_corpus_mode_places_robot_at_reference_palm(env):
    from dexplore.viewer.env_recorder import corpus_rollouts

    rs = corpus_rollouts(env)
    L = int(env.bank.lengths[0])
    assert [r.frame_count for r in rs] == [L, L]
    r = rs[0]
    # the object follows the reference object, the palm body the reference palm pose (within
    # the palm body's offset from the root frame)
    np.testing.assert_allclose(r.object_pose, env.bank.obj_pose[0, :L], atol=1e-4)
    palm = r.body_pose[:, 0, :3]
    assert np.abs(palm - env.bank.root_pose[0, :L, :3]).max() < 0.05
    # fingers close where the reference fingertips touch the object
    closed = env.bank.surf_dist[0, :L][:, [4, 8, 12, 16, 20]].mean(-1) < 0.015
    assert closed.any() and (~closed).any()
    assert r.joint_q[closed].mean() > r.joint_q[~closed].mean() + 0.05


def test_view_checkpoint_mode_from_a_trained_run(tmp_path):
    from dexplore.cli import train as train_cli
    from dexplore.cli.view import checkpoint_source

    run = tmp_path / "run"
    assert train_cli.main(["--preset", "quickstart", "--world-count", "2", "--max-sequences", "1", "--iterations", "1",
                           "--no-evaluate", "--runner.no-progress-bar", "--ppo.num-steps-per-env", "4",
                           "--run-dir", str(run)]) == 0
    source = checkpoint_source(run, worlds=1, frames=5, device="cpu")
    (r,) = source()
    assert r.frame_count == 6 and r.hand_name == "inspire" and r.world_index == 0
    assert len(r.reward_names) == 9 and r.scope_envelopes.shape == (6, 5)
    # frame 0 is the evaluation start: the reference's first frame, object at its first pose
    from dexplore.data.corpus import load_run_corpus
    from dexplore.learn.train_config import config_from_json

    cfg = config_from_json((run / "train_config.json").read_text(), "train_config.json")
    ref = load_run_corpus(cfg.corpus, cfg.references).split(cfg.split).references[0]
    assert r.sequence_name == ref.name
    np.testing.assert_allclose(r.ref_object_pose[0, :3], ref.object_pos[0], atol=1e-4)
    np.testing.assert_allclose(r.object_pose[0, :3], ref.object_pos[0], atol=1e-3)


CHROMIUM = "/usr/bin/chromium"


@pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} absent (apt-get install chromium)")
def test_browser_renders_env_rollout(env, tmp_path):
    """Headless Chromium on a rollout of the env (the README figure's grasp): the browser
    connects, hand / object / ghost / scope handles exist, the picture is not blank."""
    from dexplore.viewer.app import RolloutViewer
    from dexplore.viewer.browser import screenshot
    from dexplore.viewer.figure import grasp_rollouts

    rollouts = grasp_rollouts(env, steps=10, envelopes=env.cfg.kappa_min)
    # show the world and frame with the most fingers touching (contacts come from the physics)
    k, t = np.unravel_index(np.argmax([ro.contacts.sum(1) for ro in rollouts]), (2, rollouts[0].frame_count))
    r = rollouts[k]
    port = free_port()
    v = RolloutViewer(port=port)
    try:
        v.add_rollouts(rollouts)
        v.gui_rollout.value = v.gui_rollout.options[k]
        v.gui_playing.value = False
        v._seek(t)
        v.aim_at(r, t, distance=0.27)
        shot = tmp_path / "viewer.png"
        # Generous timeouts: CI shares 2 cores and SwiftShader renders WebGL on the CPU.
        worker = threading.Thread(target=screenshot, args=(v.url, shot), kwargs={"timeout_s": 240.0}, daemon=True)
        worker.start()
        assert v.wait_for_client(timeout=90.0), "the browser never connected over websocket"
        worker.join(timeout=250.0)
        assert not worker.is_alive() and shot.is_file()
        names = set(v.scene.handles)
        hand = [n for n in names if n.startswith("/hand/")]
        assert len(hand) >= 10, hand                         # palm and finger links
        for name in ("/object", "/reference/skeleton", "/reference/keypoints", "/reference/object",
                     "/scopes/keypoints/0", "/scopes/keypoints/4", "/scopes/object_position/0"):
            assert name in names, name
        assert not any(n.startswith(("/scopes/object_rotation", "/scopes/surface_vectors")) for n in names)
        # the ghost is the reference at the env's (sequence, frame); the object envelope sits
        # on the reference object with radius kappa (kappa_min here)
        # (viser keeps point clouds as float16: about 1e-4 m resolution here)
        np.testing.assert_allclose(v.scene.handles["/reference/keypoints"].points, r.ref_keypoints[t], atol=1e-3)
        np.testing.assert_allclose(v.scene.handles["/scopes/object_position/0"].position, r.ref_object_pose[t, :3],
                                   atol=1e-6)
        np.testing.assert_allclose(v.scene.handles["/scopes/object_position/0"].scale, [env.cfg.kappa_min[1]] * 3,
                                   rtol=1e-5)
        time.sleep(0.3)                                      # the playback thread has drawn frame t
        markers = [v.scene.handles[f"/contacts/{b}"].visible for b in r.body_names]
        assert markers == r.contacts[t].tolist()
    finally:
        v.close()
    import matplotlib.image

    img = matplotlib.image.imread(shot)[..., :3]
    assert img.shape[:2] == (800, 1280)
    # near-white background: the grey hand, orange box and blue ghost must cover a visible
    # share of the pixels
    background = np.all(img > 0.93, axis=-1)
    orange = (img[..., 0] > 0.6) & (img[..., 2] < 0.45)
    grey = (np.abs(img[..., 0] - img[..., 2]) < 0.08) & (img[..., 0] > 0.5) & (img[..., 0] < 0.85)
    assert img.std() > 0.05 and background.mean() < 0.9 and orange.sum() > 500 and grey.sum() > 5000
    assert not port_open(port)
    assert not v._thread.is_alive()
    leftovers = [t for t in threading.enumerate() if not t.daemon and t is not threading.main_thread()]
    assert leftovers == []
