"""dexplore-export: the ONNX (onnxruntime, CPU) and TorchScript files give the torch policy's
actions and the env's applied actions and PD targets on observations recorded from the env;
the manifest describes the layouts; a bad run or checkpoint writes nothing."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from deploy_helpers import eval_env, make_run

from dexplore.cli import export as export_cli
from dexplore.deploy.manifest import read_manifest
from dexplore.deploy.runtime import load_runtime
from dexplore.learn.policy_file import load_policy


def _wrist_pose_of_coords(coords: np.ndarray, X_p: np.ndarray) -> np.ndarray:
    """Palm pose (7,) of the 6 wrist coordinates (slides in the parent frame, then hinges x, y, z)."""
    from scipy.spatial.transform import Rotation as R

    rp = R.from_quat(X_p[3:])
    pos = X_p[:3] + rp.apply(coords[:3])
    rot = rp * R.from_euler("XYZ", coords[3:6])
    return np.concatenate([pos, rot.as_quat()])


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """(run folder, recorded steps): per step obs, the filter's previous action, the palm pose,
    the torch policy's action, the env's applied action and PD targets."""
    run = tmp_path_factory.mktemp("deploy") / "run"
    cfg = make_run(run)
    policy, _ = load_policy(run / "checkpoints" / "model_000001.pt", "cpu")
    env, _ = eval_env(cfg, [0, 1])
    views = env.world.torch_views()
    steps = []
    obs = env._t_obs
    for _ in range(6):
        rec = {"obs": obs.clone(), "prev": torch.from_numpy(env.prev_action.numpy()).clone(),
               "wrist": views["wrist_pose"].clone()}
        action = policy(obs)
        obs, *_ = env.step(action)
        rec.update(action=action.clone(), applied=views["actions"].clone(), targets=views["targets"].clone())
        steps.append(rec)
    return run, steps, env.world.layout


@pytest.mark.parametrize("fmt", ["onnx", "torchscript"])
def test_export_gives_the_policy_and_the_env_post_processing(recorded, fmt, tmp_path):
    run, steps, layout = recorded
    out = tmp_path / f"export-{fmt}"
    assert export_cli.main([str(run), "--format", fmt, "--out", str(out)]) == 0
    m = read_manifest(out)
    rt = load_runtime(out, m)
    saturated = 0
    for rec in steps:
        action, applied, wrist_t, fingers = rt.run(rec["obs"].numpy(), rec["prev"].numpy(), rec["wrist"].numpy())
        np.testing.assert_allclose(action, rec["action"].numpy(), atol=1e-5)
        np.testing.assert_allclose(applied, rec["applied"].numpy(), atol=1e-5)
        np.testing.assert_allclose(fingers, rec["targets"][:, 6:].numpy(), atol=1e-5)
        for w in range(len(wrist_t)):
            want = _wrist_pose_of_coords(rec["targets"][w, :6].double().numpy(), layout.wrist_X_p.astype(np.float64))
            np.testing.assert_allclose(wrist_t[w, :3], want[:3], atol=1e-5)
            assert abs(abs(float(np.dot(wrist_t[w, 3:], want[3:]))) - 1.0) < 1e-5  # same rotation (q or -q)
        saturated += int((np.abs(action) > 0.999).sum())
        # the filter is at work: the applied action is not the policy's
        assert np.abs(applied - action).max() > 1e-3
    assert saturated > 0  # the clamp was exercised


def test_manifest_describes_the_layouts(recorded, tmp_path):
    run, steps, layout = recorded
    out = tmp_path / "e"
    assert export_cli.main([str(run), "--out", str(out)]) == 0
    m = json.loads((out / "manifest.json").read_text())
    assert m["kind"] == "teacher" and m["format"] == "onnx" and (out / "policy.onnx").is_file()
    assert m["hand"]["name"] == "inspire" and m["hand"]["finger_joints"] == list(layout.finger_names)
    assert len(m["hand"]["actuated_joints"]) == 6 and len(m["hand"]["mimic"]) == 6
    blocks = m["observation"]["blocks"]
    assert blocks[-1]["start"] + blocks[-1]["size"] == m["observation"]["size"] == steps[0]["obs"].shape[1]
    assert {b["name"]: b["units"] for b in blocks}["root_lin_vel"] == "m/s, root frame"
    assert m["action"]["size"] == 12 and m["control"]["rate_hz"] == pytest.approx(30.0)
    assert m["control"]["action_smoothing"] == 0.5
    trained = [s["name"] for s in m["goals"]["sequences"] if s["trained_on"]]
    assert len(trained) == 2
    before = sorted(p.name for p in out.iterdir())
    assert export_cli.main([str(run), "--out", str(out)]) == 2  # refused: the folder exists, left as it was
    assert sorted(p.name for p in out.iterdir()) == before


def test_bad_run_or_checkpoint_writes_nothing(recorded, tmp_path, capsys):
    run, _, _ = recorded
    capsys.readouterr()
    assert export_cli.main([str(tmp_path / "nowhere"), "--out", str(tmp_path / "a")]) == 2
    assert capsys.readouterr().err == f"dexplore-export: error: no checkpoint found at {tmp_path / 'nowhere'}\n"
    bad = tmp_path / "badrun"
    (bad / "checkpoints").mkdir(parents=True)
    (bad / "train_config.json").write_text((run / "train_config.json").read_text())
    (bad / "checkpoints" / "model_000001.pt").write_bytes(b"not a checkpoint")
    (bad / "checkpoints" / "latest").write_text("model_000001.pt\n")
    assert export_cli.main([str(bad), "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("dexplore-export: error:") and "model_000001.pt" in err and "\n" not in err
    assert "Traceback" not in err
    with pytest.raises(SystemExit):  # argparse refuses the format
        export_cli.main([str(run), "--format", "tflite", "--out", str(tmp_path / "c")])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["badrun"]
