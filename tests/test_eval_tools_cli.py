"""The analysis options and subcommands of `dexplore-eval` on a tiny CPU training run: failure
phases and --tracking beside the deterministic evaluation, --noise-std (std 0 reproduces it),
compare, train-replay and envelopes; bad input ends in one line naming the file."""

from __future__ import annotations

import csv
import json

import pytest
import torch

from dexplore.cli import evaluate as eval_cli
from dexplore.cli import train as train_cli
from dexplore.data.corpus import load_corpus
from dexplore.eval.phases import corpus_phases, phase_of
from dexplore.learn.checkpoint import latest_checkpoint
from conftest import TINY_TRAIN as TINY

EVAL = ["--device", "cpu", "--split", "train", "--max-sequences", "1"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    run = tmp_path_factory.mktemp("tools") / "run"
    assert train_cli.main(TINY + ["--iterations", "1", "--run-dir", str(run), "--no-evaluate"]) == 0
    return run


def _csv_rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_eval_writes_failure_phases_tracking_and_noisy(run):
    assert eval_cli.main([str(run), *EVAL, "--tracking"]) == 0
    ev = run / "eval"
    rows = _csv_rows(ev / "train.csv")
    phases = corpus_phases(load_corpus())
    got = json.loads((ev / "train_phases.json").read_text())
    r = {**rows[0], "success": rows[0]["success"] == "True", "frames_played": int(rows[0]["frames_played"])}
    assert got["rollouts"] == 1 and got["outcomes"] == {phase_of(r, phases): 1}
    track = json.loads((ev / "train_tracking.json").read_text())
    assert [e["name"] for e in track["rollouts"]] == [rows[0]["name"]]
    lift = track["rollouts"][0]["phases"]["lift"]
    a, b = phases[rows[0]["name"]]["lift"]
    assert lift["steps"] == b - a + 1 and lift["finger_err_cm"] > 0  # recorded past a failure, too
    assert (ev / "train_tracking.txt").read_text().splitlines()[1].startswith(rows[0]["name"])
    # the noisy evaluation: std 0 is the deterministic one; its files leave the evaluation's alone
    before = (ev / "train.json").read_text()
    assert eval_cli.main([str(run), *EVAL, "--noise-std", "0", "0.5", "--noise-learned"]) == 0
    assert (ev / "train.json").read_text() == before
    noisy = json.loads((ev / "train_noisy.json").read_text())
    det = json.loads(before)["overall"]
    for k in ("success_rate", "T_err_all", "R_err_all", "E_finger_all"):
        assert noisy["results"]["0.0"][k] == det[k]
    ck = torch.load(latest_checkpoint(run / "checkpoints"), weights_only=True)
    learned = torch.exp(ck["model"]["log_std"]).tolist()
    assert noisy["results"]["0.5"]["std"] == pytest.approx([0.5 * s for s in learned])
    assert noisy["sequences"]["0.5"][0]["finger_err"] != noisy["sequences"]["0.0"][0]["finger_err"]


def test_train_replay(run, capsys):
    assert eval_cli.main(["train-replay", str(run), "--worlds", "2", "--steps", "12", "--device", "cpu"]) == 0
    res = json.loads((run / "eval" / "train_replay.json").read_text())
    assert res["worlds"] == 2 and res["steps"] == 12 and res["mean_action"] is False
    assert res["episodes_ended"] >= res["first_episodes_ended"] and res["first_episodes_ended"] <= 2
    ck = torch.load(latest_checkpoint(run / "checkpoints"), weights_only=True)
    assert res["learned_std"] == pytest.approx(torch.exp(ck["model"]["log_std"]).tolist())
    assert len(res["mean_beyond_1_share"]) == len(res["learned_std"])
    assert "training env: 2 worlds x 12 steps" in (run / "eval" / "train_replay.txt").read_text()
    # a policy-only file holds no env state: one line naming it
    from dexplore.learn.policy_file import export_policy

    slim = export_policy(latest_checkpoint(run / "checkpoints"),
                         run.parent / "slim" / "checkpoints" / "policy.pt")
    capsys.readouterr()
    assert eval_cli.main(["train-replay", str(slim), "--config", str(run / "train_config.json"),
                          "--device", "cpu"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dexplore-eval train-replay: error: ") and "policy.pt: holds no training env state" in err
    assert "Traceback" not in err


def test_envelopes(run):
    assert eval_cli.main(["envelopes", str(run)]) == 0
    res = json.loads((run / "eval" / "envelopes.json").read_text())
    assert res["rse"] is True and res["updates"] == 1
    train = load_corpus().split("train").references[:2]  # the tiny run's sequences
    phases = corpus_phases(load_corpus())
    lift = sum(phases[r.name]["lift"][1] - phases[r.name]["lift"][0] + 1 for r in train)
    assert res["groups"]["all"]["lift"]["frames"] == lift
    assert len(res["groups"]["all"]["lift"]["kappa"]) == 5


def _write_csv(path, rows):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["name", "success", "frames_played"])
        w.writeheader()
        w.writerows(rows)
    return path


def test_compare_run_folders_and_csvs(tmp_path, capsys):
    refs = [r for r in load_corpus().references if "lift" in r.meta.get("phases", {})][:2]
    n0, n1 = refs[0].name, refs[1].name
    after_lift = refs[0].meta["phases"]["lift"][1] + 2  # last played frame: the first of the move
    ok = lambda n: {"name": n, "success": "True", "frames_played": "100"}  # noqa: E731
    bad = lambda n: {"name": n, "success": "False", "frames_played": str(after_lift)}  # noqa: E731
    _write_csv(tmp_path / "rse" / "eval" / "train.csv", [ok(n0), bad(n1)])
    other = _write_csv(tmp_path / "norse.csv", [bad(n0), ok(n1)])
    assert eval_cli.main(["compare", str(tmp_path / "rse"), str(other)]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert lines[0].split()[:3] == ["sequence", "rse", str(tmp_path.name)]
    assert lines[1].split()[:2] == [n0, "1/1"] and lines[1].split()[2] == "0/1"
    assert "best of the 2 per sequence: 2/2 (100.0 %)" in out
    res = json.loads((tmp_path / "rse" / "eval" / "compare_train.json").read_text())
    assert res["best_of"]["successes"] == 2 and res["per_sequence"][n0][tmp_path.name]["stop_phase"] == "move"
    assert (tmp_path / "rse" / "eval" / "compare_train.txt").read_text().splitlines()[0] == lines[0]
    assert eval_cli.main(["compare", str(tmp_path / "rse"), str(other), "--labels", "A", "B",
                          "--out", str(tmp_path / "cmp")]) == 0
    assert json.loads((tmp_path / "cmp" / "compare_train.json").read_text())["labels"] == ["A", "B"]
    with pytest.raises(SystemExit):
        eval_cli.main(["compare", str(other), str(other), "--labels", "A"])
    assert "1 labels for 2 tables" in capsys.readouterr().err


@pytest.mark.parametrize("case", ["missing_file", "unknown_sequence", "bad_corpus", "bad_frames"])
def test_compare_bad_input_names_the_file(tmp_path, capsys, case):
    path = tmp_path / "train.csv"
    args = ["compare", str(path)]
    if case == "unknown_sequence":
        path.write_text("name,success,frames_played\nnot_a_sequence,False,3\n")
    elif case == "bad_frames":
        path.write_text(f"name,success,frames_played\n{load_corpus().references[0].name},False,abc\n")
    elif case == "bad_corpus":
        path.write_text("name,success,frames_played\nx,False,3\n")
        args += ["--corpus", str(tmp_path / "no_such_corpus")]
    assert eval_cli.main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("dexplore-eval compare: error: ") and "Traceback" not in err and len(err.splitlines()) == 1
    named = {"missing_file": "train.csv: cannot read it", "unknown_sequence": "not_a_sequence",
             "bad_corpus": "no_such_corpus", "bad_frames": "train.csv:2: frames_played must be a whole number"}[case]
    assert named in err


def test_noise_options_are_checked_before_anything_loads(tmp_path, capsys):
    for args in (["--noise-std", "-0.1"], ["--noise-std", "0.2", "--tracking"]):
        with pytest.raises(SystemExit):
            eval_cli.main([str(tmp_path / "no_run"), *args])
        assert "--noise-std wants values >= 0" in capsys.readouterr().err


def test_export_failed_needs_export_references(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        eval_cli.main([str(tmp_path / "no_run"), "--export-failed"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--export-failed goes with --export-references DIR" in err[0]
