"""dexplore.eval.phases and .per_sequence: failed evaluation rollouts are counted in the phase
that holds their last played frame, "past the lift" counts every rollout that ended after the
lift; several policies' per-sequence tables side by side, with the best of them per sequence;
`dexplore-eval compare` reads the CSVs and writes both, bad input failing in one line."""

from __future__ import annotations

import csv
import json

import pytest

from dexplore.eval.errors import EvalInputError
from dexplore.eval.per_sequence import best_of, compare, format_per_sequence, per_sequence, read_sequence_table
from dexplore.eval.phases import ended_by_phase, failure_phases, phase_counts, write_failure_phases

PHASES = {"approach": (0, 9), "close": (10, 19), "lift": (20, 29), "move": (30, 39), "retreat": (40, 49)}


def row(name: str, success: bool, played: int, ended_by: str | None = None) -> dict:
    r = {"name": name, "success": success, "frames_played": played}
    if ended_by is not None:
        r["ended_by"] = ended_by
    return r


def test_phase_counts_by_last_played_frame():
    phases = {"a": PHASES, "b": PHASES, "c": PHASES, "d": PHASES, "e": {}}
    rows = [
        row("a", False, 19),  # 19 steps from frame 0: last frame 19, still closing
        row("b", False, 20),  # last frame 20: the first lift frame
        row("c", False, 45),  # in the retreat: past the lift
        row("d", True, 50),  # a success, also past the lift
        row("e", False, 7),  # no labels
    ]
    counts, past = phase_counts(rows, phases)
    assert counts == {"success": 1, "close": 1, "lift": 1, "retreat": 1, "unlabelled": 1}
    assert list(counts) == ["success", "close", "lift", "retreat", "unlabelled"]  # time order
    assert past == 2


def test_unknown_sequence_names_it():
    with pytest.raises(KeyError, match="zzz"):
        phase_counts([row("zzz", False, 3)], {"a": PHASES})


def test_ended_by_split_per_phase_and_written(tmp_path):
    rows = [row("a", False, 25, "fingers"), row("b", False, 26, "fingers"),
            row("c", False, 35, "object_position"), row("d", True, 50, "")]
    phases = {k: PHASES for k in "abcd"}
    assert ended_by_phase(rows, phases) == {("lift", "fingers"): 2, ("move", "object_position"): 1}
    summary = write_failure_phases(tmp_path, "train", rows, phases)
    assert summary == failure_phases(rows, phases)
    assert json.loads((tmp_path / "train_phases.json").read_text()) == {
        "rollouts": 4, "outcomes": {"success": 1, "lift": 2, "move": 1}, "past_lift": 2,
        "failed_by_phase_and_limit": {"lift/fingers": 2, "move/object_position": 1}}
    text = (tmp_path / "train_phases.txt").read_text()
    assert "train: 4 rollouts; success 1, lift 2, move 1; past the lift 2" in text
    assert "lift/fingers 2, move/object_position 1" in text


def test_per_sequence_counts_stops_and_best_of():
    phases = {"a": PHASES, "b": PHASES}
    tables = {
        "p": [row("a", True, 50), row("a", False, 25), row("b", False, 45), row("b", False, 35)],
        "q": [row("a", False, 25), row("a", False, 27), row("b", True, 50), row("b", False, 45)],
    }
    table = per_sequence(tables, phases)
    assert table["a"]["p"] == {"successes": 1, "rollouts": 2, "stop_phase": "lift", "stop_frames": 25.0}
    assert table["a"]["q"] == {"successes": 0, "rollouts": 2, "stop_phase": "lift", "stop_frames": 26.0}
    assert table["b"]["p"]["stop_frames"] == 40.0 and table["b"]["q"]["stop_phase"] == "retreat"
    assert best_of(table) == (2, 4)  # a from p, b from q
    res = compare(tables, phases)
    assert res["totals"]["p"] == {"successes": 1, "rollouts": 4, "success_rate": 25.0}
    assert res["best_of"] == {"successes": 2, "rollouts": 4, "success_rate": 50.0}
    lines = format_per_sequence(res).splitlines()
    assert lines[0].split()[:3] == ["sequence", "p", "q"]
    assert lines[1].split() == ["a", "1/2", "lift@25", "0/2", "lift@26"]
    assert "best of the 2 per sequence: 2/4 (50.0 %)" in lines


def test_a_sequence_one_table_lacks_has_no_cell():
    table = per_sequence({"p": [row("a", True, 50)], "q": [row("b", False, 12)]}, {"a": PHASES, "b": PHASES})
    assert set(table["a"]) == {"p"} and set(table["b"]) == {"q"}
    assert "-" in format_per_sequence(compare({"p": [row("a", True, 50)], "q": [row("b", False, 12)]},
                                              {"a": PHASES, "b": PHASES})).splitlines()[1].split()


def _csv(path, rows, fields=("name", "success", "frames_played")):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(fields))
        w.writeheader()
        w.writerows(rows)
    return path


@pytest.mark.parametrize("case,message", [
    ("missing", "no_such.csv: cannot read it"),
    ("columns", "bad.csv: not a dexplore-eval per-sequence CSV (no column frames_played)"),
    ("unknown", "bad.csv:2: sequence 'zzz' is not in the corpus"),
    ("frames", "bad.csv:2: frames_played must be a whole number, got 'abc'"),
    ("success", "bad.csv:3: success must be True or False, got 'yes'"),
])
def test_read_sequence_table_names_the_file_and_line(tmp_path, case, message):
    bad = tmp_path / "bad.csv"
    if case == "columns":
        bad.write_text("name,success\na,False\n")
    elif case == "unknown":
        _csv(bad, [{"name": "zzz", "success": "False", "frames_played": "3"}])
    elif case == "frames":
        _csv(bad, [{"name": "a", "success": "False", "frames_played": "abc"}])
    elif case == "success":
        _csv(bad, [{"name": "a", "success": "False", "frames_played": "3"},
                   {"name": "a", "success": "yes", "frames_played": "3"}])
    with pytest.raises(EvalInputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        read_sequence_table(tmp_path / ("no_such.csv" if case == "missing" else "bad.csv"), {"a": PHASES})


def test_read_sequence_table_parses_the_values(tmp_path):
    path = _csv(tmp_path / "t.csv", [{"name": "a", "success": "True", "frames_played": "50", "ended_by": ""},
                                     {"name": "a", "success": "False", "frames_played": "21", "ended_by": "fingers"}],
                ("name", "success", "frames_played", "ended_by"))
    rows = read_sequence_table(path, {"a": PHASES})
    assert [(r["success"], r["frames_played"], r["ended_by"]) for r in rows] == [(True, 50, ""), (False, 21, "fingers")]
