"""experiments/eval_phases.py: failed evaluation rollouts are counted in the phase that holds
their last played frame, and "past the lift" counts every rollout that ended after the lift."""

from __future__ import annotations

import csv
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("eval_phases", REPO / "experiments" / "eval_phases.py")
eval_phases = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(eval_phases)
phase_counts = eval_phases.phase_counts
PHASES = {"approach": (0, 9), "close": (10, 19), "lift": (20, 29), "move": (30, 39), "retreat": (40, 49)}


def row(name: str, success: bool, played: int) -> dict:
    return {"name": name, "success": str(success), "frames_played": str(played)}


def test_phase_counts_by_last_played_frame():
    phases = {"a": PHASES, "b": PHASES, "c": PHASES, "d": PHASES, "e": {}}
    rows = [
        row("a", False, 20),  # last frame 19: still closing
        row("b", False, 21),  # last frame 20: the first lift frame
        row("c", False, 45),  # in the retreat: past the lift
        row("d", True, 50),  # a success, also past the lift
        row("e", False, 7),  # no labels
    ]
    counts, past = phase_counts(rows, phases)
    assert counts == {"success": 1, "close": 1, "lift": 1, "retreat": 1, "unlabelled": 1}
    assert past == 2


def test_unknown_sequence_names_it():
    with pytest.raises(KeyError, match="zzz"):
        phase_counts([row("zzz", False, 3)], {"a": PHASES})


def test_cli_on_the_bundled_corpus(tmp_path):
    from dexplore.data.corpus import load_corpus

    ref = next(r for r in load_corpus().references if "lift" in r.meta.get("phases", {}))
    lift_end = ref.meta["phases"]["lift"][1]
    path = tmp_path / "train.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["name", "success", "frames_played"])
        w.writeheader()
        w.writerow(row(ref.name, False, lift_end + 2))  # one frame after the lift: "move"
    out = subprocess.run([sys.executable, str(REPO / "experiments" / "eval_phases.py"), str(path)],
                         capture_output=True, text=True, cwd=REPO, check=True).stdout
    assert "1 rollouts; move 1; past the lift 1" in out


def test_cli_rejects_a_csv_without_its_columns(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("name,success\nx,False\n")
    res = subprocess.run([sys.executable, str(REPO / "experiments" / "eval_phases.py"), str(bad)],
                         check=False, capture_output=True, text=True, cwd=REPO)
    assert res.returncode != 0 and "frames_played" in res.stderr and "bad.csv" in res.stderr


def test_ended_by_split_per_phase():
    rows = [{**row("a", False, 25), "ended_by": "fingers"}, {**row("b", False, 26), "ended_by": "fingers"},
            {**row("c", False, 35), "ended_by": "object_position"}, {**row("d", True, 50), "ended_by": ""}]
    split = eval_phases.ended_by_phase(rows, {k: PHASES for k in "abcd"})
    assert split == {("lift", "fingers"): 2, ("move", "object_position"): 1}


@pytest.mark.parametrize("per_sequence", [False, True])
@pytest.mark.parametrize("case", ["missing_file", "unknown_sequence", "bad_corpus", "bad_frames"])
def test_cli_bad_input_names_the_file(tmp_path, case, per_sequence):
    csv_path = tmp_path / "train.csv"
    args = [str(csv_path)] + (["--per-sequence"] if per_sequence else [])
    if case == "unknown_sequence":
        csv_path.write_text("name,success,frames_played\nnot_a_sequence,False,3\n")
    elif case == "bad_frames":
        from dexplore.data.corpus import load_corpus

        csv_path.write_text(f"name,success,frames_played\n{load_corpus().references[0].name},False,abc\n")
    elif case == "bad_corpus":
        csv_path.write_text("name,success,frames_played\nx,False,3\n")
        args += ["--corpus", str(tmp_path / "no_such_corpus")]
    res = subprocess.run([sys.executable, str(REPO / "experiments" / "eval_phases.py"), *args],
                         check=False, capture_output=True, text=True, cwd=REPO)
    assert res.returncode != 0 and "Traceback" not in res.stderr
    named = {"missing_file": "train.csv", "unknown_sequence": "not_a_sequence", "bad_corpus": "no_such_corpus",
             "bad_frames": "train.csv:2: frames_played must be a whole number, got 'abc'"}[case]
    assert named in res.stderr


def test_per_sequence_counts_and_best_of():
    phases = {"a": PHASES, "b": PHASES}
    tables = {
        "p": [row("a", True, 50), row("a", False, 25), row("b", False, 45), row("b", False, 35)],
        "q": [row("a", False, 25), row("a", False, 26), row("b", True, 50), row("b", False, 45)],
    }
    table = eval_phases.per_sequence(tables, phases)
    assert table == {"a": {"p": (1, 2, "lift"), "q": (0, 2, "lift")},
                     "b": {"p": (0, 2, "retreat"), "q": (1, 2, "retreat")}}
    assert eval_phases.best_of(table) == (2, 4)  # a from p, b from q


def _csv(path, rows):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["name", "success", "frames_played"])
        w.writeheader()
        w.writerows(rows)


def test_cli_per_sequence_on_the_bundled_corpus(tmp_path):
    from dexplore.data.corpus import load_corpus

    refs = [r for r in load_corpus().references if "lift" in r.meta.get("phases", {})][:2]
    n0, n1 = refs[0].name, refs[1].name
    lift_end = refs[0].meta["phases"]["lift"][1]
    (tmp_path / "rse").mkdir()
    (tmp_path / "norse").mkdir()
    _csv(tmp_path / "rse" / "train.csv", [row(n0, True, 100), row(n1, False, lift_end + 2)])
    _csv(tmp_path / "norse" / "train.csv", [row(n0, False, lift_end + 2), row(n1, True, 100)])
    cmd = [sys.executable, str(REPO / "experiments" / "eval_phases.py"), "--per-sequence",
           str(tmp_path / "rse" / "train.csv"), str(tmp_path / "norse" / "train.csv")]
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, check=True).stdout
    lines = out.splitlines()
    assert lines[0].split() == ["sequence", "rse", "norse"]
    assert lines[1].split()[:2] == [n0, "1/1"] and lines[1].split()[2] == "0/1"
    assert "best of the 2 per sequence: 2/2 (100.0 %)" in out
    labelled = subprocess.run(cmd + ["--labels", "A", "B"], capture_output=True, text=True, cwd=REPO, check=True).stdout
    assert labelled.splitlines()[0].split() == ["sequence", "A", "B"]
    bad = subprocess.run(cmd + ["--labels", "A"], capture_output=True, text=True, cwd=REPO, check=False)
    assert bad.returncode != 0 and "1 labels for 2 CSVs" in bad.stderr
