"""experiments/bench_train.py on the CPU at 2 worlds: the three rates come out positive, `--sim`
solver overrides reach the world and are recorded in the JSON row, a bad one is refused by name.
(The figures themselves are GPU measurements; this checks the script runs as the plan calls it.)"""

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "experiments" / "bench_train.py"


def test_bench_train_runs_with_solver_overrides(tmp_path):
    out = tmp_path / "bt.json"
    r = subprocess.run([sys.executable, str(SCRIPT), "--device", "cpu", "--worlds", "2", "--steps", "2",
                        "--iterations", "1", "--rollout-steps", "4", "--sim", "iterations=5", "ls_iterations=5",
                        "--out", str(out)], capture_output=True, text=True, timeout=900, cwd=REPO)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "solver overrides {'iterations': 5, 'ls_iterations': 5}" in r.stdout
    (row,) = json.loads(out.read_text())
    assert row["sim_overrides"] == {"iterations": 5, "ls_iterations": 5} and row["worlds"] == 2
    for k in ("bare_env_steps_per_s", "env_env_steps_per_s", "train_env_steps_per_s"):
        assert row[k] > 0, k
    bad = subprocess.run([sys.executable, str(SCRIPT), "--device", "cpu", "--sim", "substeps=3"],
                         capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert bad.returncode != 0 and "bench_train.py: --sim 'substeps=3'" in bad.stderr
    assert not (tmp_path / "bench_train.json").exists()  # refused before anything ran or was written
