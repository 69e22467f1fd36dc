"""A run trained with relative paths (a hand spec file, a corpus folder) evaluates from
another working directory: train_config.json records them as absolute paths."""

from __future__ import annotations

import json
import shutil

from conftest import TINY_TRAIN

from dexplore.assets.hands import spec_file_of
from dexplore.cli import evaluate as eval_cli
from dexplore.cli import train as train_cli
from dexplore.data.corpus import default_corpus_path


def test_run_with_relative_spec_and_corpus_evaluates_from_elsewhere(tmp_path, monkeypatch):
    work, elsewhere = tmp_path / "work", tmp_path / "elsewhere"
    (work / "hand").mkdir(parents=True)
    elsewhere.mkdir()
    bundled = spec_file_of("inspire").parent
    for name in ("spec.toml", "inspire_right.xml"):
        shutil.copy(bundled / name, work / "hand" / name)
    (work / "corpus").mkdir()
    for name in ("mug_000.npz", "box_000.npz"):
        shutil.copy(default_corpus_path() / name, work / "corpus" / name)
    monkeypatch.chdir(work)
    assert train_cli.main(TINY_TRAIN + ["--hand", "hand/spec.toml", "--corpus", "corpus", "--split", "all",
                                        "--world-count", "2", "--iterations", "1", "--no-evaluate",
                                        "--run-dir", str(tmp_path / "run")]) == 0
    saved = json.loads((tmp_path / "run" / "train_config.json").read_text())
    assert saved["env"]["hand"] == str(work / "hand" / "spec.toml")
    assert saved["corpus"] == str(work / "corpus")
    monkeypatch.chdir(elsewhere)
    assert eval_cli.main([str(tmp_path / "run"), "--split", "all", "--max-sequences", "1", "--device", "cpu"]) == 0
    assert (tmp_path / "run" / "eval" / "all.json").is_file()
