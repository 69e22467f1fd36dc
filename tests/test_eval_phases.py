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


@pytest.mark.parametrize("case", ["missing_file", "unknown_sequence", "bad_corpus"])
def test_cli_bad_input_names_the_file(tmp_path, case):
    csv_path = tmp_path / "train.csv"
    args = [str(csv_path)]
    if case == "unknown_sequence":
        csv_path.write_text("name,success,frames_played\nnot_a_sequence,False,3\n")
    elif case == "bad_corpus":
        csv_path.write_text("name,success,frames_played\nx,False,3\n")
        args += ["--corpus", str(tmp_path / "no_such_corpus")]
    res = subprocess.run([sys.executable, str(REPO / "experiments" / "eval_phases.py"), *args],
                         check=False, capture_output=True, text=True, cwd=REPO)
    assert res.returncode != 0 and "Traceback" not in res.stderr
    named = {"missing_file": "train.csv", "unknown_sequence": "not_a_sequence", "bad_corpus": "no_such_corpus"}[case]
    assert named in res.stderr
