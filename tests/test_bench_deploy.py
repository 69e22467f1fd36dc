"""experiments/bench_deploy.py's student part on the CPU at a few steps: its random paper-size
student is one that today's Controller accepts, and every timed part comes out positive (the
figures themselves are measurements; this checks the script runs)."""

import json

from experiments.bench_deploy import main


def test_bench_deploy_student_runs(tmp_path):
    out = tmp_path / "d.json"
    assert main(["--what", "student", "--backends", "onnxruntime", "--steps", "2", "--warmup", "1",
                 "--threads", "1", "--out", str(out)]) == 0
    (row,) = json.loads(out.read_text())["student_results"]
    assert row["backend"] == "onnxruntime"
    parts = [v for k, v in row.items() if k.endswith("_s")] + list(row["model_parts"].values())
    assert parts and all(p["median_ms"] > 0 for p in parts)
