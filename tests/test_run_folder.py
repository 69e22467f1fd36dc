"""claim_run_folder: the one 'folder already holds a run / --overwrite' check that dexplore-train
and dexplore-distill use: the refusal line, and --overwrite deleting the run's files and only those."""

from __future__ import annotations

import re

import pytest

from dexplore.cli.distill import DISTILL_RUN_FILES
from dexplore.learn.errors import RunFolderError
from dexplore.learn.run_folder import claim_run_folder


def _run(folder, files):
    (folder / "checkpoints").mkdir(parents=True)
    (folder / "checkpoints" / "model_10.pt").write_bytes(b"x")
    for name in files:
        (folder / name).write_text("{}")
    (folder / "notes.txt").write_text("mine")   # not the run's: never deleted


def test_empty_folder_is_claimed_silently(tmp_path, capsys):
    claim_run_folder(tmp_path / "new", False, "dexplore-train")
    claim_run_folder(tmp_path, False, "dexplore-distill", files=DISTILL_RUN_FILES)
    assert capsys.readouterr().out == ""


def test_train_run_refused_then_overwritten(tmp_path, capsys):
    _run(tmp_path, ("metrics.jsonl", "train_config.json"))
    with pytest.raises(RunFolderError) as e:
        claim_run_folder(tmp_path, False, "dexplore-train")
    assert str(e.value) == (f"{tmp_path} already holds a run (metrics.jsonl, train_config.json, "
                            f"1 checkpoint(s)): pass --resume {tmp_path} to continue it, --overwrite to replace it, "
                            f"or another --run-dir")
    claim_run_folder(tmp_path, True, "dexplore-train", delete=False)   # a rank > 0: checks, deletes nothing
    assert (tmp_path / "metrics.jsonl").is_file() and capsys.readouterr().out == ""
    claim_run_folder(tmp_path, True, "dexplore-train")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]
    assert capsys.readouterr().out == (f"dexplore-train: --overwrite: deleted the previous run in {tmp_path} "
                                       f"(metrics.jsonl, train_config.json, 1 checkpoint(s))\n")


def test_student_run_files_count_as_a_run(tmp_path, capsys):
    (tmp_path / "distill_config.json").write_text("{}")
    with pytest.raises(RunFolderError, match=rf"^{re.escape(str(tmp_path))} already holds a run \(distill_config\.json\)"):
        claim_run_folder(tmp_path, False, "dexplore-distill", files=DISTILL_RUN_FILES)
    _run(tmp_path / "s", ("metrics.jsonl", "teacher_task.json"))
    claim_run_folder(tmp_path / "s", True, "dexplore-distill", files=DISTILL_RUN_FILES)
    assert sorted(p.name for p in (tmp_path / "s").iterdir()) == ["notes.txt"]
    assert "dexplore-distill: --overwrite: deleted the previous run" in capsys.readouterr().out


def test_resolve_student_run_outside_a_student_run_names_the_target(tmp_path):
    from dexplore.learn.student_actor import resolve_student_run

    for target in (tmp_path, tmp_path / "checkpoints" / "model_000001.pt"):
        with pytest.raises(RunFolderError, match=rf"^{re.escape(str(target))}: not a dexplore-distill run folder"):
            resolve_student_run(target)
