"""The large corpus: its full plan (objects and per-split counts, without synthesising it),
a reduced build through ``dexplore-corpus`` with held-out objects (splits disjoint, counts,
the index, the same sequences with several workers), and bad arguments."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dexplore.assets.object_families import FAMILY_OBJECTS, UNSEEN_OBJECTS
from dexplore.assets.objects import object_names
from dexplore.cli.corpus import main as corpus_main
from dexplore.data import load_corpus
from dexplore.data.synthetic.generate import generate_object_sequences, plan_corpus
from dexplore.data.synthetic.presets import corpus_preset


def _object_of(name: str) -> str:
    return name.rsplit("_", 1)[0]


def test_large_preset_plan_has_the_asked_sizes_and_disjoint_objects():
    preset = corpus_preset("large")
    assert len(preset.objects) == len(set(preset.objects)) >= 40
    assert set(object_names()) <= set(preset.objects)
    plan = plan_corpus(list(preset.objects), preset.per_object, 0, 0.2, preset.unseen_objects)
    by_split = {s: [n for n, v in plan.items() if v == s] for s in ("train", "test", "unseen_objects")}
    assert len(plan) == len(preset.objects) * preset.per_object >= 400
    assert {s: len(v) for s, v in by_split.items()} == {"train": 378, "test": 94, "unseen_objects": 88}
    objects = {s: {_object_of(n) for n in v} for s, v in by_split.items()}
    assert objects["unseen_objects"] == set(UNSEEN_OBJECTS)
    assert not objects["unseen_objects"] & (objects["train"] | objects["test"])
    assert objects["test"] <= objects["train"]  # test: unseen sequences of seen objects
    assert len(objects["train"] | objects["unseen_objects"]) >= 40
    # every family holds out one object and trains on the others
    trained_families = {FAMILY_OBJECTS[o].family for o in objects["train"] if o in FAMILY_OBJECTS}
    assert trained_families == {FAMILY_OBJECTS[o].family for o in UNSEEN_OBJECTS}
    assert plan == plan_corpus(list(preset.objects), preset.per_object, 0, 0.2, preset.unseen_objects)
    assert plan != plan_corpus(list(preset.objects), preset.per_object, 1, 0.2, preset.unseen_objects)


def test_default_preset_is_the_bundled_corpus_plan():
    preset = corpus_preset("default")
    bundled = load_corpus()
    plan = plan_corpus(list(preset.objects), preset.per_object, bundled.info["seed"], bundled.info["test_fraction"])
    assert plan == dict(zip(bundled.names, bundled.splits))


OBJECTS = ["box_060x060x060", "ellipsoid_050x035x030", "cylinder_r025_h080"]


@pytest.fixture(scope="module")
def reduced(tmp_path_factory):
    """A corpus of one sequence of each of 3 family objects, the cylinder held out."""
    out = tmp_path_factory.mktemp("reduced") / "c"
    corpus_main(["--out", str(out), "--objects", *OBJECTS, "--unseen-objects", "cylinder_r025_h080",
                 "--per-object", "1", "--workers", "2", "--tries", "4"])
    return out


def test_reduced_corpus_with_held_out_objects(reduced):
    out, objects = reduced, OBJECTS
    corpus = load_corpus(out)
    assert len(corpus) == 3 and corpus.object_names() == sorted(objects)
    train, test, unseen = (corpus.split(s) for s in ("train", "test", "unseen_objects"))
    assert (len(train), len(test), len(unseen)) == (1, 1, 1)
    assert unseen.object_names() == ["cylinder_r025_h080"]
    assert "cylinder_r025_h080" not in train.object_names() + test.object_names()
    assert not set(train.names) & set(test.names)
    assert len(corpus.split("all")) == 3
    index = json.loads((out / "index.json").read_text())
    assert index["unseen_objects"] == ["cylinder_r025_h080"]
    assert {r["name"]: r["split"] for r in index["sequences"]} == dict(zip(corpus.names, corpus.splits))
    # two worker processes wrote what one process makes
    again = generate_object_sequences("ellipsoid_050x035x030", 1, 0, tries=4)
    for ref in again:
        np.testing.assert_array_equal(corpus.get(ref.name).keypoints, ref.keypoints.astype(np.float32))
        np.testing.assert_array_equal(corpus.get(ref.name).object_pos, ref.object_pos.astype(np.float32))


@pytest.mark.parametrize("args, message", [
    (["--objects", "box_060x060x060", "--unseen-objects", "sphere"], "not among the corpus objects"),
    (["--objects", "box_060x060x060", "--unseen-objects", "box_060x060x060"], "every object is held out"),
    (["--objects", "box_999"], "unknown objects box_999"),
])
def test_bad_corpus_arguments_fail_in_one_line(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as exc:
        corpus_main(["--out", str(tmp_path / "c"), *args])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "c").exists()


@pytest.mark.slow  # a training step and an evaluation on CPU (family objects through the sim)
def test_train_on_it_and_evaluate_the_unseen_objects(reduced, tmp_path, capsys):
    from conftest import TINY_TRAIN

    from dexplore.cli import evaluate as eval_cli
    from dexplore.cli import train as train_cli

    run = tmp_path / "run"
    assert train_cli.main(TINY_TRAIN + ["--corpus", str(reduced), "--iterations", "1", "--no-evaluate",
                                        "--run-dir", str(run)]) == 0
    assert eval_cli.main([str(run), "--split", "unseen_objects", "test", "--device", "cpu"]) == 0
    summary = json.loads((run / "eval/summary.json").read_text())
    assert set(summary["splits"]) == {"unseen_objects", "test"}
    assert summary["splits"]["unseen_objects"]["sequences"] == 1
    rows = json.loads((run / "eval/unseen_objects.json").read_text())["sequences"]
    assert [(r["name"], r["object"]) for r in rows] == [("cylinder_r025_h080_000", "cylinder_r025_h080")]
