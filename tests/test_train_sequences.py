"""Training on named sequences (`dexplore-train --sequences NAME ...`): the corpus subset by name,
its errors, the run's first line, and a tiny CPU run that trains and evaluates on exactly those
sequences."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest

from conftest import TINY_TRAIN, user_error
from dexplore.cli import train as train_cli
from dexplore.data.corpus import load_corpus
from dexplore.data.reference import ReferenceError
from dexplore.eval.run_report import trained_names
from dexplore.learn.errors import LearnConfigError


def test_subset_by_name_keeps_corpus_order_then_max_sequences():
    c = load_corpus()
    train = c.split("train").names
    picked = (train[5], train[1], train[3])
    sub = c.subset("train", names=picked)
    assert sub.names == (train[1], train[3], train[5])  # corpus order, not the order given
    assert set(sub.splits) == {"train"}
    assert c.subset("train", 2, picked).names == (train[1], train[3])
    assert c.subset("train").names == train  # no names: the whole split, as before


def test_subset_refuses_a_name_the_split_lacks_naming_it():
    c = load_corpus()
    test_name = c.split("test").names[0]
    with pytest.raises(ReferenceError) as e:
        c.subset("train", names=("box_000", "nope_001", test_name))
    msg = str(e.value)
    assert f"no sequence 'nope_001', '{test_name}' in the 'train' split ({test_name} in another split)" in msg
    assert "box_000" in msg.split("its sequences: ")[1]


def test_config_refuses_a_repeated_or_empty_name():
    for bad in (["box_000", "box_000"], [""]):
        cfg, _ = train_cli.parse_args(["--preset", "quickstart", "--sequences", *bad])
        with pytest.raises(LearnConfigError, match="--sequences names each sequence once"):
            cfg.validate()
    cfg, _ = train_cli.parse_args(["--preset", "quickstart", "--sequences", "box_000", "mug_000"])
    assert cfg.validate().sequences == ("box_000", "mug_000")
    assert trained_names(cfg, "train") == ("box_000", "mug_000") and trained_names(cfg, "test") == ()


def test_first_line_names_the_chosen_sequences():
    assert train_cli.sequences_phrase(2, 36, "train", ("mug_000", "box_000")) == \
        "2 of 36 train sequences (--sequences mug_000, box_000)"
    names = tuple(f"s{i}" for i in range(6))
    assert train_cli.sequences_phrase(6, 36, "train", names) == \
        "6 of 36 train sequences (--sequences s0, s1, s2, s3, ...)"


def test_a_run_trains_and_evaluates_on_the_named_sequences(tmp_path):
    run = tmp_path / "run"
    args = TINY_TRAIN + ["--max-sequences", "0", "--eval-max-sequences", "0", "--iterations", "1",
                         "--sequences", "box_000", "mug_000", "--run-dir", str(run)]
    res = subprocess.run([sys.executable, "-m", "dexplore.cli.train", *args], capture_output=True, text=True,
                         timeout=900)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    assert "2 of 36 train sequences (--sequences box_000, mug_000)" in res.stdout
    prov = json.loads((run / "provenance.json").read_text())
    assert prov["corpus_sequences"] == ["mug_000", "box_000"]  # corpus order
    with open(run / "eval" / "train.csv") as f:
        evaluated = [row["name"] for row in csv.DictReader(f)]
    assert evaluated == ["mug_000", "box_000"]
    assert json.loads((run / "train_config.json").read_text())["sequences"] == ["box_000", "mug_000"]


def test_an_unknown_name_fails_in_one_line_before_any_run_folder(tmp_path):
    run = tmp_path / "run"
    res = subprocess.run([sys.executable, "-m", "dexplore.cli.train", *TINY_TRAIN, "--sequences", "box_000",
                          "apple_009", "--run-dir", str(run)], capture_output=True, text=True, timeout=600)
    assert res.returncode == 2
    assert user_error(res.stderr, "dexplore-train").startswith("no sequence 'apple_009' in the 'train' split")
    assert not run.exists()


def test_eval_plays_the_named_sequences_of_each_split(tmp_path):
    """`dexplore-eval RUN --sequences`: each split that holds some of the names plays those, a
    split holding none is skipped saying so, and a name in no evaluated split fails in one line
    before any rollout."""
    run = tmp_path / "run"
    assert train_cli.main(TINY_TRAIN + ["--iterations", "1", "--no-evaluate", "--run-dir", str(run)]) == 0
    c = load_corpus()
    train_name, test_name = c.split("train").names[2], c.split("test").names[1]
    res = subprocess.run([sys.executable, "-m", "dexplore.cli.evaluate", str(run), "--split", "train", "test",
                          "--sequences", test_name, train_name, "--device", "cpu"],
                         capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    for split, name in (("train", train_name), ("test", test_name)):
        with open(run / "eval" / f"{split}.csv") as f:
            assert [row["name"] for row in csv.DictReader(f)] == [name]
    res = subprocess.run([sys.executable, "-m", "dexplore.cli.evaluate", str(run), "--split", "train",
                          "--sequences", test_name, "--device", "cpu"], capture_output=True, text=True, timeout=600)
    assert res.returncode == 2
    assert user_error(res.stderr, "dexplore-eval") == (
        f"--sequences: '{test_name}' not in the evaluated split(s) train of the corpus")
