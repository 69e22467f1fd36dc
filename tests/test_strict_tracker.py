"""The strict tracker (EnvConfig.task = "strict"): its terminations fire at its fixed thresholds in a
hand-computed case, its observation shows the robot reference's joint and root targets, and a tiny
strict-tracking run trains on CPU through dexplore-train."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

pytest.importorskip("dex_retargeting")

from conftest import TINY_TRAIN  # noqa: E402

from dexplore.assets import load_hand  # noqa: E402
from dexplore.baselines.retarget import Retargeter  # noqa: E402
from dexplore.data.corpus import default_corpus_path, load_corpus  # noqa: E402
from dexplore.data.processing import trim  # noqa: E402
from dexplore.data.robot_reference import save_robot_reference  # noqa: E402
from dexplore.env import DexploreEnv, EnvConfig  # noqa: E402
from dexplore.env.strict import STRICT_ENABLED, robot_corpus  # noqa: E402
from dexplore.sim.config import SimConfig  # noqa: E402

FRAMES = 12


@pytest.fixture(scope="module")
def retargeted():
    spec = load_hand("inspire")
    refs = load_corpus(default_corpus_path()).references
    r = Retargeter(spec, "inspire")
    return spec, [r.retarget(trim(ref, 0, FRAMES)) for ref in refs[:2]]


def test_terminations_fire_at_the_thresholds(retarget_env):
    env, shifts = retarget_env
    env.step(torch.zeros(env.num_envs, env.num_actions))
    kp_thr, pos_thr, _ = env.cfg.strict_thresholds
    err, crit = env.errors.numpy(), env.criterion.numpy()
    # the hand starts on its reference (palm and finger angles): a few mm of keypoint error after a
    # step; the object at rest moves well under a millimetre. So each world's error is its shift.
    for w, (dk, dp) in enumerate(shifts):
        assert abs(err[w, 0] - dk) < 0.012, (w, err[w])
        assert abs(err[w, 1] - dp) < 0.002, (w, err[w])
    expect_kp = [dk > kp_thr for dk, _ in shifts]
    expect_pos = [dp > pos_thr for _, dp in shifts]
    np.testing.assert_array_equal(crit[:, 0].astype(bool), expect_kp)
    np.testing.assert_array_equal(crit[:, 1].astype(bool), expect_pos)
    np.testing.assert_array_equal(crit[:, 3:5], 0)  # D and contacts are off
    np.testing.assert_array_equal(env.done.numpy().astype(bool), np.array(expect_kp) | np.array(expect_pos))
    envelope = env.scopes.envelope.numpy()[..., :3].reshape(-1, 3)  # fixed at the thresholds: no scopes
    np.testing.assert_allclose(envelope, np.broadcast_to(env.cfg.strict_thresholds, envelope.shape), rtol=1e-6)


@pytest.fixture(scope="module")
def retarget_env(retargeted):
    spec, (rob, _) = retargeted
    later = (np.arange(FRAMES) >= 1)[:, None]
    # (keypoint shift, object shift) [m] from frame 1 on, either side of the 5-cm thresholds
    shifts = [(0.0, 0.04), (0.0, 0.06), (0.065, 0.0), (0.0, 0.0)]
    robots = []
    for i, (dk, dp) in enumerate(shifts):
        up = np.array([0, 0, 1], np.float32)
        robots.append(rob.replace(name=f"shift{i}", object_pos=rob.object_pos + dp * up * later,
                                  keypoints=rob.keypoints + (dk * np.array([1, 0, 0], np.float32) * later)[:, None]))
    corpus = robot_corpus(robots, spec, splits=("train",) * len(robots))
    n = len(robots)
    env = DexploreEnv(spec, corpus, EnvConfig(hand="inspire", world_count=n, device="cpu", task="strict"),
                      SimConfig(world_count=n), world_sequences=np.arange(n))
    # evaluation's reset starts every world at frame 0 on its own sequence and switches the criteria
    # off; switch the strict tracker's back on to watch them fire
    env.reset_for_evaluation(np.arange(n))
    env.enabled.assign(np.array(STRICT_ENABLED, np.int32))
    return env, shifts


def test_observation_shows_the_joint_and_root_targets(retarget_env, retargeted):
    """After the main row (unchanged), each goal horizon's strict block holds the robot reference's
    joint angles minus the hand's and its root position minus the hand's (root frame), at the
    clamped frame ahead: checked against the robot reference itself."""
    from scipy.spatial.transform import Rotation

    from dexplore.env.hand_points import observation_layout

    env, _ = retarget_env
    spec, (rob, _) = retargeted
    env.reset_for_evaluation(np.arange(env.num_envs))
    for _ in range(2):
        env.step(torch.zeros(env.num_envs, env.num_actions))
    main = observation_layout(spec, env.cfg.horizons)
    J, H = spec.num_finger_dofs, len(env.cfg.horizons)
    assert env.obs_layout[:len(main)] == main and env.main_obs_dim == main[-1][1] + main[-1][2]
    assert env.num_obs == env.main_obs_dim + H * (J + 3) == env.obs.shape[1]
    blocks = {n: (s, k) for n, s, k in env.obs_layout}
    obs, q, root, frame = env.obs.numpy(), env.world.joint_q.numpy(), env.world.wrist_pose.numpy(), env.frame.numpy()
    assert not env.cfg.heading_only and frame.min() >= 1
    seen = 0.0
    for w in range(env.num_envs):  # every world tracks rob's joints and root (only keypoints / object shifted)
        inv = Rotation.from_quat(root[w, 3:]).inv()
        for j, k in enumerate(env.cfg.horizons):
            f = min(frame[w] + k, rob.num_frames - 1)
            s, z = blocks[f"strict{j}/joint_delta"]
            np.testing.assert_allclose(obs[w, s:s + z], rob.joint_q[f] - q[w], atol=1e-5)
            s, z = blocks[f"strict{j}/root_pos_delta"]
            np.testing.assert_allclose(obs[w, s:s + z], inv.apply(rob.root_pose[f, :3] - root[w, :3]), atol=1e-5)
            seen = max(seen, float(np.abs(rob.joint_q[f] - q[w]).max()))
    assert seen > 1e-3  # the targets are not where the hand already is


def test_tiny_strict_run_trains(retargeted, tmp_path):
    from dexplore.cli import train as train_cli

    spec, robots = retargeted
    folder = tmp_path / "robot_refs"
    for r in robots:
        save_robot_reference(r.replace(meta={**r.meta, "split": "train"}), folder / f"{r.name}.npz")
    run = tmp_path / "run"
    argv = TINY_TRAIN + ["--task", "strict", "--corpus", str(folder), "--iterations", "2", "--run-dir", str(run),
                         "--no-evaluate"]
    assert train_cli.main(argv) == 0
    lines = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert len(lines) == 2
    cfg = json.loads((run / "train_config.json").read_text())
    assert cfg["env"]["task"] == "strict"
    assert any("strict_joint_error" in k for k in lines[-1]), sorted(lines[-1])
    # the strict run evaluates on its robot references and exports its rollouts as robot references
    from dexplore.cli import evaluate as eval_cli
    from dexplore.data.robot_reference import load_robot_references

    out = tmp_path / "exported"
    assert eval_cli.main([str(run), "--split", "train", "--max-sequences", "1", "--device", "cpu",
                          "--export-references", str(out), "--export-failed"]) == 0  # success or not
    assert "strict tracker" in (run / "eval" / "table1.md").read_text()
    (exported,) = load_robot_references(out)
    np.testing.assert_array_equal(exported.human_fingertips, robots[0].human_fingertips)
    # its policy takes the strict row (joint and root targets after the main row): evaluation built
    # that env above; dexplore-export, whose observer builds the main row only, refuses it in one line
    from dexplore.deploy.errors import DeployError
    from dexplore.deploy.export import export_run

    with pytest.raises(DeployError, match=r"model_\d+\.pt: a strict-tracker policy \(--task strict\)"):
        export_run(run, "torchscript", tmp_path / "export")
    assert not (tmp_path / "export").exists()


def test_strict_starts_reach_the_grasp_and_the_lift():
    """The strict tracker starts on its robot reference (palm and fingers), so its uniform start
    frames cover the whole sequence, not only the approach frames a Dexplore palm start (fingers at
    zero) is limited to."""
    spec = load_hand("inspire")
    ref = load_corpus(default_corpus_path()).references[0]
    end = ref.meta["phases"]["lift"][1] + 1
    rob = Retargeter(spec, "inspire").retarget(trim(ref, 0, end))
    env = DexploreEnv(spec, robot_corpus([rob], spec, splits=("train",)),
                      EnvConfig(hand="inspire", world_count=2, device="cpu", task="strict"), SimConfig(world_count=2))
    approach_only = env.bank.startable[0, :end].astype(bool)
    assert not approach_only.all()  # the grasp and the lift are no Dexplore palm starts
    starts = set()
    for _ in range(12):
        env._reset_masked(env.all_worlds)
        frames = env.frame.numpy()
        starts.update(int(f) for f in frames)
        q = env.world.joint_q.numpy()
        for w, f in enumerate(frames):  # every start sits on the reference's finger angles
            np.testing.assert_allclose(q[w], rob.joint_q[f], atol=1e-5)
    assert any(not approach_only[f] for f in starts), sorted(starts)


def test_robot_corpus_keeps_every_recorded_split(retargeted):
    """A robot reference's recorded split holds, held-out objects included; one without a split
    falls back to the name hash, as a human corpus does."""
    spec, (rob, _) = retargeted
    robots = [rob.replace(name=f"r{i}", meta={**rob.meta, "split": s})
              for i, s in enumerate(("train", "test", "unseen_objects"))]
    corpus = robot_corpus(robots + [rob.replace(name="r3", meta={})], spec)
    assert corpus.splits[:3] == ("train", "test", "unseen_objects")
    assert corpus.splits[3] in ("train", "test")
    assert len(corpus.split("unseen_objects")) == 1
