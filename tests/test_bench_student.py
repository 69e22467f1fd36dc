"""experiments/bench_student.py on the CPU at a tiny size: the parameter counts add up and every
timing comes out positive (the figures themselves are measurements; this checks the script runs)."""

import json

from experiments.bench_student import main


def test_bench_student_runs_and_counts_parameters(tmp_path):
    out = tmp_path / "s.json"
    rows = main(["--device", "cpu", "--batch", "2", "--points", "48", "--proprio-dim", "10", "--priv-dim", "12",
                 "--warmup", "1", "--replays", "1", "--out", str(out)])
    saved = json.loads(out.read_text())
    c = saved["parameters"]
    assert c["total"] == c["pointnet"] + c["prior"] + c["encoder"] + c["decoder"] + c["goal_tokens"]
    assert c["act_path"] == c["total"] - c["encoder"] and c["goal_tokens"] == 36 + 60 + 36
    assert saved["rows"] == rows and rows[0]["batch"] == 2 and rows[0]["points"] == 48
    assert all(rows[0][k] > 0 for k in ("act_ms", "pointnet_ms", "train_fwd_bwd_ms"))
