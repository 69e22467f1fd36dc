"""dexplore-export of a vision student: the ONNX (onnxruntime, CPU) and TorchScript files give the
torch student's actions, the env's applied actions and PD targets on observations recorded from
the env with two goal settings; the manifest describes the student's observation, camera, goals
and latent."""

from __future__ import annotations

import json

import numpy as np
import pytest
from deploy_helpers import make_student_run, record_student

from dexplore.cli import export as export_cli
from dexplore.deploy.manifest import read_manifest
from dexplore.deploy.runtime import load_runtime
from dexplore.learn.checkpoint import latest_checkpoint
from dexplore.learn.student_actor import load_student

# the exporter's caveat on advanced indexing (wrong results for negative indices) must not apply
pytestmark = pytest.mark.filterwarnings("error:Exporting aten")

GOAL_SETTINGS = {"all": ("wrist", "fingertips", "object"), "wrist": ("wrist",)}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    root = tmp_path_factory.mktemp("student-export")
    cfg, run = make_student_run(root)
    student, ck = load_student(latest_checkpoint(run / "checkpoints"), "cpu")
    recs = {name: record_student(cfg, student, ck, goals)[0] for name, goals in GOAL_SETTINGS.items()}
    return run, student, recs


@pytest.mark.parametrize("fmt", ["onnx", "torchscript"])
def test_student_export_gives_the_student_and_the_env_post_processing(recorded, fmt, tmp_path):
    run, student, recs = recorded
    out = tmp_path / f"export-{fmt}"
    assert export_cli.main([str(run), "--format", fmt, "--out", str(out)]) == 0
    m = read_manifest(out)
    assert m["kind"] == "student"
    rt = load_runtime(out, m)
    for name, steps in recs.items():
        masks = {tuple(r["inputs"][4][0]) for r in steps}
        assert masks == {tuple(float(g in GOAL_SETTINGS[name]) for g in m["goals"]["groups"])}
        for rec in steps:
            assert rec["inputs"][2].sum() > 0  # the camera saw something
            action, applied, wrist_t, fingers = rt.run(*rec["inputs"])
            np.testing.assert_allclose(action, rec["action"], atol=1e-5)
            np.testing.assert_allclose(applied, rec["applied"], atol=1e-5)
            np.testing.assert_allclose(fingers, rec["targets"][:, 6:], atol=1e-5)
            assert wrist_t.shape == (2, 7) and np.allclose(np.linalg.norm(wrist_t[:, 3:], axis=1), 1.0, atol=1e-5)
    # the goal settings and the latent matter: the same inputs with other masks / eps act otherwise
    x = list(recs["all"][0]["inputs"])
    base = rt.run(*x)[0]
    x_mask, x_eps = list(x), list(x)
    x_mask[4] = np.zeros_like(x[4])
    x_eps[5] = np.zeros_like(x[5])
    assert np.abs(rt.run(*x_mask)[0] - base).max() > 1e-4
    assert np.abs(rt.run(*x_eps)[0] - base).max() > 1e-4


def test_student_manifest(recorded, tmp_path):
    run, student, recs = recorded
    out = tmp_path / "e"
    assert export_cli.main([str(run), "--out", str(out)]) == 0
    m = json.loads((out / "manifest.json").read_text())
    o = m["observation"]
    assert o["proprio_size"] == student.proprio_dim == o["blocks"][-1]["start"] + o["blocks"][-1]["size"]
    assert o["history"] == 2 and o["num_points"] == 64 and m["io"]["inputs"]["points"] == [64, 3]
    assert {b["name"] for b in o["blocks"]} >= {"h0/wrist_pos", "h2/joint_pos", "onset", "keypoint_cloud"}
    assert [g["size"] for g in o["goal_groups"]] == [student.goal_dims[g] for g in ("wrist", "fingertips", "object")]
    c = m["camera"]
    assert (c["width"], c["height"]) == (24, 24) and c["fx"] == pytest.approx(24 / 640 * 320 / np.tan(np.radians(37.5)))
    assert m["latent"]["dim"] == 16 and "once per episode" in m["latent"]["eps"]
    assert m["control"]["rate_hz"] == pytest.approx(30.0) and m["hand"]["name"] == "inspire"
    assert "encoder" not in json.dumps(m["io"])
    assert export_cli.main([str(run), "--out", str(out)]) == 2  # the folder exists: refused


def test_bad_student_checkpoint_writes_nothing(recorded, tmp_path, capsys):
    import shutil

    run, _, _ = recorded
    bad = tmp_path / "badrun"
    shutil.copytree(run, bad, ignore=shutil.ignore_patterns("tensorboard"))
    ck = latest_checkpoint(bad / "checkpoints")
    ck.write_bytes(b"not a checkpoint")
    capsys.readouterr()
    assert export_cli.main([str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("dexplore-export: error:") and ck.name in err and "\n" not in err
    assert not (tmp_path / "out").exists() and sorted(p.name for p in tmp_path.iterdir()) == ["badrun"]
