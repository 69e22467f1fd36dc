"""dexplore-distill on CPU: a tiny teacher trained here, a few DAgger iterations on the quickstart
corpus (the reconstruction loss falls), checkpoints, resume, dexplore-eval of the student with
latent samples; bad input (missing or foreign teacher, malformed camera or goal option) fails
with one line naming the problem and writes nothing."""

from __future__ import annotations

import json
import shutil

import pytest
import torch

from conftest import TINY_TRAIN

import _standins_tmp  # TEMPORARY until parts A and B land in main

_standins_tmp.install()

from dexplore.cli import distill as distill_cli
from dexplore.cli import evaluate as eval_cli
from dexplore.cli import train as train_cli
from dexplore.learn.checkpoint import latest_checkpoint, load_checkpoint

DISTILL = ["--preset", "quickstart", "--world-count", "2", "--device", "cpu", "--no-progress-bar",
           "--eval-max-sequences", "1"]


@pytest.fixture(scope="module")
def teacher(tmp_path_factory):
    run = tmp_path_factory.mktemp("teacher") / "run"
    assert train_cli.main(TINY_TRAIN + ["--iterations", "1", "--no-evaluate", "--run-dir", str(run)]) == 0
    return run


def _metrics(run):
    return [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]


def test_distill_checkpoint_resume_evaluate(teacher, tmp_path, capsys):
    run = tmp_path / "student"
    assert distill_cli.main(DISTILL + ["--teacher", str(teacher), "--run-dir", str(run), "--iterations", "6",
                                       "--no-evaluate"]) == 0
    lines = _metrics(run)
    assert [m["iteration"] for m in lines] == list(range(1, 7))
    assert all(m["loss/reconstruction"] > 0 and m["loss/kl"] >= 0 for m in lines)
    assert [m["teacher_mix"] for m in lines] == pytest.approx([1.0, 0.75, 0.5, 0.25, 0.0, 0.0])
    assert all(m["beta"] >= lines[0]["beta"] for m in lines) and lines[-1]["beta"] > lines[0]["beta"]
    assert any(run.joinpath("tensorboard").iterdir())
    for f in ("distill_config.json", "teacher_task.json", "checkpoints/latest"):
        assert (run / f).is_file(), f
    ck = load_checkpoint(latest_checkpoint(run / "checkpoints"))  # weights_only=True inside
    assert ck["iteration"] == 6 and ck["kind"] == "dexplore-student" and ck["dims"]["hand"] == "inspire"
    # resume: the same run goes on to the new total from the checkpoint's weights
    assert distill_cli.main(["--resume", str(run), "--iterations", "7", "--no-evaluate"]) == 0
    lines = _metrics(run)
    assert [m["iteration"] for m in lines] == list(range(1, 8))
    ck7 = load_checkpoint(latest_checkpoint(run / "checkpoints"))
    assert ck7["iteration"] == 7 and ck7["total_env_steps"] == 7 * 8 * 2
    assert not all(torch.equal(ck["student"][k], ck7["student"][k]) for k in ck["student"])
    # a flag that would change the resumed run is refused by name
    capsys.readouterr()
    with pytest.raises(SystemExit, match=r"--goal would change it"):
        distill_cli.main(["--resume", str(run), "--goal", "none"])
    # dexplore-eval evaluates the student like any policy, with the vision metrics
    assert eval_cli.main([str(run), "--split", "train", "--max-sequences", "1", "--device", "cpu",
                          "--goal", "wrist"]) == 0
    summary = json.loads((run / "eval/summary.json").read_text())["splits"]["train"]
    assert 0.0 <= summary["success_rate"] <= 100.0 and 0.0 <= summary["contact_ratio"] <= 100.0
    assert "vision_success_rate" in summary and (run / "eval/table2.md").is_file()
    assert eval_cli.main([str(run), "--split", "train", "--max-sequences", "1", "--device", "cpu",
                          "--latent-samples", "2", "--out", str(tmp_path / "samples")]) == 0
    out = json.loads((tmp_path / "samples/eval/train.json").read_text())
    assert out["overall"]["rollouts"] == 2 and out["overall"]["fingertip_spread_cm"] > 0.0
    # a student is no teacher
    _one_line_error(capsys, DISTILL + ["--teacher", str(run), "--run-dir", str(tmp_path / "x")],
                    "not a dexplore-train teacher", tmp_path / "x")


def _held_out_reconstruction(trainer, batch) -> float:
    with torch.no_grad():
        action, _ = trainer.student.forward_train(*trainer._student_inputs(batch), batch["priv"], batch["eps"])
        return float(((action - batch["teacher_action"]) ** 2).sum(-1).mean())


def test_reconstruction_loss_falls(teacher, tmp_path):
    """A rollout collected before training, held out: the student's reconstruction of the
    teacher's actions on it falls over a few DAgger iterations (the teacher acts throughout, so
    the held-out states stay in the distribution the student trains on)."""
    from dexplore.data.corpus import load_run_corpus

    cfg, _, _ = distill_cli.parse_args(DISTILL + ["--teacher", str(teacher), "--world-count", "4",
                                                  "--dagger.teacher-mix-iterations", "1000", "--no-tensorboard"])
    cfg = cfg.validate()
    module, _, _, tcfg, hand = distill_cli.load_teacher(cfg, "cpu")
    task = distill_cli.distill_task(tcfg, cfg, "cpu")
    seqs = load_run_corpus(task.corpus, task.references).subset(task.split, task.max_sequences)
    trainer = distill_cli.build_trainer(cfg, task, seqs, hand, module, tmp_path / "run")
    trainer.env.reset()
    trainer.sobs.reset()
    trainer._ready = True
    trainer._collect()
    held = {k: v.reshape(-1, *v.shape[2:]).clone() for k, v in trainer.buf.items()}
    assert held["point_mask"].any() and held["teacher_action"].abs().max() > 0
    before = _held_out_reconstruction(trainer, held)
    trainer.learn(6)
    trainer.close()
    after = _held_out_reconstruction(trainer, held)
    assert after < 0.5 * before, (before, after)


def _one_line_error(capsys, argv, match, where=None):
    capsys.readouterr()
    try:
        code = distill_cli.main(argv)
        err = capsys.readouterr().err.strip().splitlines()
    except SystemExit as e:
        code, err = 2, [str(e)]
    assert code == 2
    last = [x for x in err if not x.startswith("dexplore-distill: loading")]
    assert len(last) == 1 and match in last[0], err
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
