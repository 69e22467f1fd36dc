"""dexplore-table1's CPU toy preset: the Inspire's four rows train, evaluate and land in table1.md
beside the paper's figures (the Allegro's rows, not asked for, are listed as not run); a second
call resumes: every finished row is skipped."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("dex_retargeting")

from dexplore.cli.table1 import PAPER, ROWS, main  # noqa: E402


@pytest.mark.slow
def test_toy_table_for_one_hand_then_resume(tmp_path, capsys):
    out = tmp_path / "t1"
    assert main(["--out", str(out), "--toy", "--hands", "inspire", "--budget-s", "120"]) == 0
    for row in ROWS:
        rec = json.loads((out / "rows" / f"inspire-{row}.json").read_text())
        assert rec["budget_s"] == 120 and rec["card"] and "train" in rec["splits"], rec
        assert 0.0 <= rec["splits"]["train"]["success_rate"] <= 100.0
    table = (out / "table1.md").read_text()
    lines = [ln for ln in table.splitlines() if ln.startswith("| inspire") or ln.startswith("| allegro")]
    ours = [ln for ln in lines if "| train |" in ln or "| train (" in ln]
    assert len(ours) == 4 and all("| inspire |" in ln for ln in ours)
    # the toy exports its (failed) rollout too: one of one train sequence has a reference
    assert json.loads((out / "rows" / "inspire-dextrack-ours.json").read_text())["coverage"] == {"train": [1, 1]}
    assert any("| train (1 of 1 with a reference) |" in ln for ln in ours)
    assert sum("not run" in ln for ln in lines) == 4  # the Allegro's rows
    for (hand, row), figures in PAPER.items():
        assert any(f"| {hand} |" in ln and "paper" in ln and figures[3] in ln for ln in lines), (hand, row)
    assert (out / "refs" / "inspire-anyteleop" / "quality.json").is_file()
    assert any((out / "refs" / "inspire-ours").glob("*.npz"))
    capsys.readouterr()
    assert main(["--out", str(out), "--toy", "--hands", "inspire", "--budget-s", "120"]) == 0
    printed = capsys.readouterr().out
    assert printed.count("skipping") == 4


def test_budget_cell_says_when_a_row_is_a_toy():
    """A toy row trains one iteration whatever its cap: its Budget cell says so; a real row's is the cap."""
    from dexplore.cli.table1 import table_markdown

    split = {"R_err_success": 0.1, "R_err_all": 0.2, "T_err_success": 1.0, "T_err_all": 2.0,
             "E_finger_success": 1.5, "E_finger_all": 2.5, "success_rate": 50.0}
    rec = {"card": "NVIDIA H100", "budget_s": 1800.0, "commit": {"commit": "abc"}, "splits": {"train": split}}
    real = table_markdown({("inspire", "dexplore"): dict(rec, toy=False)})
    toy = table_markdown({("inspire", "dexplore"): dict(rec, toy=True)})
    row = next(ln for ln in real.splitlines() if "| train |" in ln)
    assert "| 1800 | abc |" in row
    row = next(ln for ln in toy.splitlines() if "| train |" in ln)
    assert "| 1800 (toy: 1 iteration) | abc |" in row


def test_w_ours_counts_the_sequences_without_a_reference_as_failed():
    """DexTrack w/ Ours tracks only the sequences Dexplore solved: its success is over every
    sequence of the split, and a split with no reference shows 0 % with no errors."""
    from dexplore.cli.table1 import table_markdown

    split = {"R_err_success": 0.1, "R_err_all": 0.2, "T_err_success": 1.0, "T_err_all": 2.0,
             "E_finger_success": 1.5, "E_finger_all": 2.5, "success_rate": 80.0}
    rec = {"card": "NVIDIA H100", "budget_s": 1800.0, "commit": {"commit": "abc"}, "splits": {"train": split},
           "coverage": {"train": [9, 36], "test": [0, 9]}}
    lines = table_markdown({("inspire", "dextrack-ours"): rec}).splitlines()
    train = next(ln for ln in lines if "| train (9 of 36 with a reference) |" in ln)
    assert "| 20.0 |" in train  # 80 % of the 9 tracked sequences = 20 % of 36
    test = next(ln for ln in lines if "| test (0 of 9 with a reference) |" in ln)
    assert "| - / - | - / - | - / - | 0.0 |" in test
