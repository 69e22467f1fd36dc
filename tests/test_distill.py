"""dexplore-distill on CPU: a tiny teacher trained here, a few DAgger iterations on the quickstart
corpus (the reconstruction loss falls), checkpoints, resume, dexplore-eval of the student with
latent samples; bad input (missing or foreign teacher, malformed camera or goal option) fails
with one line naming the problem and writes nothing."""

from __future__ import annotations

import copy
import dataclasses
import json
import shutil

import numpy as np
import pytest
import torch

from conftest import TINY_TRAIN


from dexplore.cli import distill as distill_cli
from dexplore.cli import evaluate as eval_cli
from dexplore.cli import train as train_cli
from dexplore.learn.checkpoint import latest_checkpoint, load_checkpoint

DISTILL = ["--preset", "quickstart", "--world-count", "2", "--device", "cpu", "--no-progress-bar",
           "--eval-max-sequences", "1"]


SHORT_FRAMES = 40
"""Frames kept of each reference: every rollout (DAgger episodes, evaluation) is this short."""


@pytest.fixture(scope="module")
def teacher(tmp_path_factory):
    """A one-iteration dexplore-train run on the first 40 frames of two bundled sequences."""
    from dexplore.data.corpus import load_run_corpus
    from dexplore.data.reference import save_reference

    root = tmp_path_factory.mktemp("teacher")
    files = []
    for r in load_run_corpus(None, ()).subset("train", 2).references:
        n = SHORT_FRAMES
        short = r.replace(keypoints=r.keypoints[:n], joint_rotations=r.joint_rotations[:n], object_pos=r.object_pos[:n],
                          object_quat=r.object_quat[:n], meta={**r.meta, "split": "train"})
        files.append(str(save_reference(short, root / f"{r.name}.npz")))
    run = root / "run"
    assert train_cli.main(TINY_TRAIN + ["--iterations", "1", "--no-evaluate", "--run-dir", str(run),
                                        "--references", *files]) == 0
    return run


def _metrics(run):
    return [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]


def test_distill_checkpoint_resume_evaluate(teacher, tmp_path, capsys):
    run = tmp_path / "student"
    assert distill_cli.main(DISTILL + ["--teacher", str(teacher), "--run-dir", str(run), "--iterations", "4",
                                       "--no-evaluate"]) == 0
    lines = _metrics(run)
    assert [m["iteration"] for m in lines] == list(range(1, 5))
    assert all(m["loss/reconstruction"] > 0 and m["loss/kl"] >= 0 for m in lines)
    assert [m["teacher_mix"] for m in lines] == pytest.approx([1.0, 0.75, 0.5, 0.25])
    assert lines[-1]["teacher_step_share"] < lines[0]["teacher_step_share"] == 1.0
    assert all(m["beta"] >= lines[0]["beta"] for m in lines) and lines[-1]["beta"] > lines[0]["beta"]
    assert any(run.joinpath("tensorboard").iterdir())
    for f in ("distill_config.json", "teacher_task.json", "checkpoints/latest"):
        assert (run / f).is_file(), f
    ck = load_checkpoint(latest_checkpoint(run / "checkpoints"))  # weights_only=True inside
    assert ck["iteration"] == 4 and ck["kind"] == "dexplore-student" and ck["dims"]["hand"] == "inspire"
    # resume: the same run goes on to the new total from the checkpoint's weights
    assert distill_cli.main(["--resume", str(run), "--iterations", "5", "--no-evaluate"]) == 0
    lines = _metrics(run)
    assert [m["iteration"] for m in lines] == list(range(1, 6))
    ck7 = load_checkpoint(latest_checkpoint(run / "checkpoints"))
    assert ck7["iteration"] == 5 and ck7["total_env_steps"] == 5 * 8 * 2
    assert not all(torch.equal(ck["student"][k], ck7["student"][k]) for k in ck["student"])
    # what a resume restores is the checkpoint's learner state, bit for bit
    from dexplore.data.corpus import load_run_corpus
    from dexplore.learn.distill_config import distill_config_from_json

    cfg = distill_config_from_json((run / "distill_config.json").read_text(), "distill_config.json").validate()
    module, _, _, tcfg, hand = distill_cli.load_teacher(cfg, "cpu")
    task = distill_cli.distill_task(tcfg, cfg, "cpu")
    seqs = load_run_corpus(task.corpus, task.references).subset(task.split, task.max_sequences)
    trainer = distill_cli.build_trainer(cfg, task, seqs, hand, module, run)
    assert trainer.resume() == 5
    for k, v in trainer.student.state_dict().items():
        assert torch.equal(v, ck7["student"][k]), k
    opt = trainer.optimizer.state_dict()["state"]
    for i, st in ck7["optimizer"]["state"].items():
        assert all(torch.equal(opt[i][k], st[k]) for k in st)
    assert torch.equal(trainer.eps, ck7["eps"]) and torch.equal(trainer.generator.get_state(), ck7["generator"])
    trainer.close()
    assert [m["iteration"] for m in _metrics(run)] == list(range(1, 6))
    # a flag that would change the resumed run is refused by name
    _one_line_error(capsys, ["--resume", str(run), "--goal", "none"], f"--resume {run} continues that run with its "
                    f"saved config; --goal would change it")
    # dexplore-eval evaluates the student like any policy, with the vision metrics
    assert eval_cli.main([str(run), "--split", "train", "--max-sequences", "1", "--device", "cpu",
                          "--goal", "wrist"]) == 0
    summary = json.loads((run / "eval/summary.json").read_text())["splits"]["train"]
    assert 0.0 <= summary["success_rate"] <= 100.0 and 0.0 <= summary["contact_ratio"] <= 100.0
    assert "vision_success_rate" in summary and (run / "eval/table2.md").is_file()
    capsys.readouterr()
    assert eval_cli.main([str(run), "--split", "train", "--max-sequences", "1", "--device", "cpu",
                          "--latent-samples", "2", "--out", str(tmp_path / "samples")]) == 0
    said = capsys.readouterr().out
    assert "standard error over 2 prior samples per sequence) over 1 sequences" in said and "palm" not in said
    out = json.loads((tmp_path / "samples/eval/train.json").read_text())
    assert out["overall"]["rollouts"] == 2 and out["overall"]["fingertip_spread_cm"] > 0.0
    # the two samples of a sequence see one camera (pose, noise) and differ by their latent eps
    actor = _played_student(run, samples=2)
    cam = actor.sobs.camera
    for name in ("cam_pose", "cam_pose_est"):
        a = getattr(cam, name).numpy()
        np.testing.assert_array_equal(a[0], a[1], err_msg=name)
    assert not torch.equal(actor.eps[0], actor.eps[1])
    # a student is no teacher
    _one_line_error(capsys, DISTILL + ["--teacher", str(run), "--run-dir", str(tmp_path / "x")],
                    "not a dexplore-train teacher", tmp_path / "x")


def _played_student(run, samples):
    """A StudentActor of ``run`` after `evaluate` played ``samples`` prior samples of one train
    sequence, as ``dexplore-eval --latent-samples`` does."""
    from dexplore.assets import load_hand
    from dexplore.data.corpus import load_run_corpus
    from dexplore.eval.rollout import evaluate
    from dexplore.learn.student_actor import StudentActor, load_student, resolve_student_run

    _, ckpt, cfg = resolve_student_run(run)
    hand = load_hand(cfg.env.hand)
    student, ck = load_student(ckpt, "cpu", hand=hand.name)
    actor = StudentActor(student, ck, seed=0, source=ckpt)
    evaluate(actor, hand, load_run_corpus(cfg.corpus, cfg.references).subset("train", 1),
             dataclasses.replace(cfg.env, device="cpu"), cfg.sim, repeats=samples)
    return actor


def test_reconstruction_loss_falls(teacher, tmp_path):
    """Five DAgger iterations: on the dataset they aggregated (every collected step), the trained
    student's reconstruction of the teacher's actions is under half that of the untrained one."""
    from dexplore.data.corpus import load_run_corpus

    cfg, _, _ = distill_cli.parse_args(DISTILL + ["--teacher", str(teacher), "--no-tensorboard"])
    cfg = cfg.validate()
    module, _, _, tcfg, hand = distill_cli.load_teacher(cfg, "cpu")
    task = distill_cli.distill_task(tcfg, cfg, "cpu")
    seqs = load_run_corpus(task.corpus, task.references).subset(task.split, task.max_sequences)
    trainer = distill_cli.build_trainer(cfg, task, seqs, hand, module, tmp_path / "run")
    untrained = copy.deepcopy(trainer.student)
    seen = []
    collect = trainer._collect

    def collect_and_keep():
        out = collect()
        seen.append({k: v.reshape(-1, *v.shape[2:]).clone() for k, v in trainer.buf.items()})
        return out

    trainer._collect = collect_and_keep
    scopes = trainer.env.scopes
    envelope0, cdf0 = scopes.envelope.numpy().copy(), scopes.cdf.numpy().copy()
    trainer.learn(5)
    trainer.close()
    # the counts were folded in after every rollout: start weights moved, the envelopes did not
    assert scopes.updates == 5 and scopes.pending_steps == 0
    assert (scopes.cdf.numpy() != cdf0).any()
    assert (scopes.envelope.numpy() == envelope0).all()
    data = {k: torch.cat([b[k] for b in seen]) for k in seen[0]}
    assert data["point_mask"].any() and data["teacher_action"].abs().max() > 0
    before, after = _reconstruction(untrained, trainer, data), _reconstruction(trainer.student, trainer, data)
    assert after < 0.5 * before, (before, after)


def _reconstruction(student, trainer, batch) -> float:
    with torch.no_grad():
        action, _ = student.forward_train(*trainer._student_inputs(batch), batch["priv"], batch["eps"])
        return float(((action - batch["teacher_action"]) ** 2).sum(-1).mean())


def _one_line_error(capsys, argv, match, where=None):
    capsys.readouterr()
    assert distill_cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    last = [x for x in err if not x.startswith("dexplore-distill: loading")]
    assert len(last) == 1 and last[0].startswith("dexplore-distill: error: ") and match in last[0], err
    if where is not None:
        assert not where.exists()


def test_bad_input_is_one_line_and_writes_nothing(teacher, tmp_path, capsys):
    out = tmp_path / "never"
    base = DISTILL + ["--run-dir", str(out)]
    _one_line_error(capsys, base + ["--teacher", str(tmp_path / "missing")], "no such run folder", out)
    _one_line_error(capsys, base, "--teacher RUN is needed", out)
    _one_line_error(capsys, base + ["--teacher", str(teacher), "--goal", "wrsit"], "unknown goal group 'wrsit'", out)
    _one_line_error(capsys, base + ["--teacher", str(teacher), "--student-obs.camera.width", "0"], "camera", out)
    # a teacher whose policy does not fit its task (another hand's or observation layout's)
    foreign = tmp_path / "foreign"
    shutil.copytree(teacher, foreign)
    cfg = json.loads((foreign / "train_config.json").read_text())
    cfg["env"]["horizons"] = [1, 2]
    (foreign / "train_config.json").write_text(json.dumps(cfg))
    _one_line_error(capsys, base + ["--teacher", str(foreign)], "another observation layout", out)
    cfg["env"]["hand"] = "allegro"
    cfg["env"]["horizons"] = [1, 2, 4, 8]
    (foreign / "train_config.json").write_text(json.dumps(cfg))
    _one_line_error(capsys, base + ["--teacher", str(foreign)], "allegro", out)


def test_help_and_presets():
    import subprocess
    import sys

    from dexplore.learn.distill_config import distill_preset_names, load_distill_preset

    out = subprocess.run([sys.executable, "-m", "dexplore.cli.distill", "--help"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0 and "--teacher" in out.stdout and "quickstart" in out.stdout, out.stderr
    assert {"quickstart", "gpu"} <= set(distill_preset_names())
    for name in distill_preset_names():
        cfg = load_distill_preset(name).validate()
        assert cfg.world_count >= 1


def test_presets_parse_without_warnings():
    """Every preset's nested fields (e.g. student.sa_mlps, a tuple of tuples) load as the types
    the config declares, so tyro parses them without a warning on stderr."""
    import warnings

    from dexplore.learn.distill_config import distill_preset_names

    for name in distill_preset_names():
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            cfg, _, _ = distill_cli.parse_args(["--preset", name, "--teacher", "runs/x"])
        assert all(type(w) is tuple for w in cfg.student.sa_mlps), (name, cfg.student.sa_mlps)
