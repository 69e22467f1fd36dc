"""A distillation started with a relative --teacher resumes from another working directory:
distill_config.json names the teacher by its absolute path."""

from __future__ import annotations

import json

from conftest import TINY_TRAIN

from dexplore.cli import distill as distill_cli
from dexplore.cli import train as train_cli

DISTILL = ["--preset", "quickstart", "--world-count", "2", "--device", "cpu", "--no-progress-bar", "--no-evaluate"]


def test_relative_teacher_resumes_from_elsewhere(tmp_path, monkeypatch):
    from dexplore.data.corpus import load_run_corpus
    from dexplore.data.reference import save_reference

    work, elsewhere = tmp_path / "work", tmp_path / "elsewhere"
    work.mkdir()
    elsewhere.mkdir()
    files = []
    for r in load_run_corpus(None, ()).subset("train", 2).references:  # 30-frame episodes keep it quick
        short = r.replace(keypoints=r.keypoints[:30], joint_rotations=r.joint_rotations[:30],
                          object_pos=r.object_pos[:30], object_quat=r.object_quat[:30])
        files.append(str(save_reference(short, work / f"{r.name}.npz")))
    monkeypatch.chdir(work)
    assert train_cli.main(TINY_TRAIN + ["--iterations", "1", "--no-evaluate", "--run-dir", "teacher",
                                        "--references", *files]) == 0
    assert distill_cli.main(DISTILL + ["--teacher", "teacher", "--run-dir", str(tmp_path / "student"),
                                       "--iterations", "1"]) == 0
    saved = json.loads((tmp_path / "student" / "distill_config.json").read_text())
    assert saved["teacher"] == str(work / "teacher")
    monkeypatch.chdir(elsewhere)
    assert distill_cli.main(["--resume", str(tmp_path / "student"), "--iterations", "2", "--no-evaluate"]) == 0
    lines = (tmp_path / "student" / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(x)["iteration"] for x in lines] == [1, 2]
