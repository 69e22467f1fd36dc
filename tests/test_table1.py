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
    ours = [ln for ln in lines if "| train |" in ln]
    assert len(ours) == 4 and all("| inspire |" in ln for ln in ours)
    assert sum("not run" in ln for ln in lines) == 4  # the Allegro's rows
    for (hand, row), figures in PAPER.items():
        assert any(f"| {hand} |" in ln and "paper" in ln and figures[3] in ln for ln in lines), (hand, row)
    assert (out / "refs" / "inspire-anyteleop" / "quality.json").is_file()
    assert any((out / "refs" / "inspire-ours").glob("*.npz"))
    capsys.readouterr()
    assert main(["--out", str(out), "--toy", "--hands", "inspire", "--budget-s", "120"]) == 0
    printed = capsys.readouterr().out
    assert printed.count("skipping") == 4
