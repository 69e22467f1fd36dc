"""dexplore-distill's sim-to-real camera options (depth noise, pixel dropout, extrinsics error per
episode): off by default, and a run with them given as 0 is bit-identical to one without;
given, they are logged, saved in distill_config.json and change what the student learns from."""

from __future__ import annotations

import json

import torch
from deploy_helpers import DISTILL, make_run

from dexplore.cli import distill as distill_cli
from dexplore.learn.checkpoint import latest_checkpoint, load_checkpoint

OPTIONS = {"depth-noise": "0.003", "pixel-dropout": "0.1", "pose-jitter-pos": "0.01", "pose-jitter-rot": "0.02"}


def _flags(values):
    return [x for k, v in values.items() for x in (f"--student-obs.camera.{k}", v)]


def _run(root, teacher, name, extra):
    run = root / name
    assert distill_cli.main(DISTILL + ["--teacher", str(teacher), "--run-dir", str(run), *extra]) == 0
    ck = load_checkpoint(latest_checkpoint(run / "checkpoints"))
    return ck["student"], json.loads((run / "distill_config.json").read_text())["student_obs"]["camera"]


def test_camera_randomization_is_off_by_default_logged_and_saved(tmp_path, capsys):
    make_run(tmp_path / "teacher", gain=3.0)
    teacher = tmp_path / "teacher"
    plain, cam = _run(tmp_path, teacher, "plain", [])
    assert cam["depth_noise"] == cam["pixel_dropout"] == cam["pose_jitter_pos"] == cam["pose_jitter_rot"] == 0.0
    assert "sim-to-real camera" not in capsys.readouterr().out
    zeros, _ = _run(tmp_path, teacher, "zeros", _flags({k: "0" for k in OPTIONS}))
    assert all(torch.equal(plain[k], zeros[k]) for k in plain)  # off: the same run, bit for bit
    on, cam = _run(tmp_path, teacher, "on", _flags(OPTIONS))
    assert (cam["depth_noise"], cam["pixel_dropout"], cam["pose_jitter_pos"], cam["pose_jitter_rot"]) == (
        0.003, 0.1, 0.01, 0.02)
    out = capsys.readouterr().out
    assert "sim-to-real camera: depth noise N(0, 0.003 m), pixel dropout 0.1, extrinsics error" in out
    assert not all(torch.equal(plain[k], on[k]) for k in plain)
    assert distill_cli.main(DISTILL + ["--teacher", str(teacher), "--run-dir", str(tmp_path / "bad"),
                                       "--student-obs.camera.pixel-dropout", "0.95"]) == 2
    assert "pixel_dropout" in capsys.readouterr().err
