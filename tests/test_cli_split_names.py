"""A misspelt split name is one line and exit status 2 in dexplore-train (--split, --eval-splits)
and dexplore-eval (--split), before any run folder is written or any training runs."""

from __future__ import annotations

import pytest

from dexplore.cli import evaluate as eval_cli
from dexplore.cli import train as train_cli


def test_train_refuses_a_bad_split_before_writing_the_run(tmp_path, capsys):
    run = tmp_path / "run"
    assert train_cli.main(["--preset", "quickstart", "--run-dir", str(run), "--split", "tset"]) == 2
    err = capsys.readouterr().err
    assert "dexplore-train: error: --split must be train, test or all, got 'tset'" in err
    assert "Traceback" not in err
    # --eval-splits is read only by the final evaluation: refused up front, not after training
    assert train_cli.main(["--preset", "quickstart", "--run-dir", str(run), "--eval-splits", "train", "unseen"]) == 2
    err = capsys.readouterr().err
    assert "--eval-splits: unknown split(s) 'unseen' (known: train, test, unseen_objects, all)" in err
    assert "Traceback" not in err and sum("error" in line for line in err.splitlines()) == 1
    assert not run.exists()


def test_eval_refuses_a_bad_split_by_name(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        eval_cli.main([str(tmp_path), "--split", "train", "tset"])
    assert e.value.code == 2
    assert "argument --split: invalid choice: 'tset'" in capsys.readouterr().err
