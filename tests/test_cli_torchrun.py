"""`dexplore-train` under torchrun with two CPU ranks (gloo), end to end: a fresh run trains,
checkpoints and leaves its process group (exit status 0), and a second fresh run into the same
folder is refused by name on every rank. (Every rank now checks the folder before rank 0 writes
into it: a later rank could find rank 0's fresh files and refuse the run. That race depends on
timing, seen once by hand; this test passed without the fix too, so it guards the launch path,
not the race.)"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _torchrun(run_dir: Path) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
           "-m", "dexplore.cli.train", "--preset", "quickstart", "--world-count", "4", "--max-sequences", "2",
           "--iterations", "2", "--no-evaluate", "--ppo.num-steps-per-env", "4", "--run-dir", str(run_dir)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=REPO)


def test_two_rank_training_runs_and_refuses_a_held_folder(tmp_path: Path):
    run = tmp_path / "run"
    r = _torchrun(run)
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    assert (run / "checkpoints" / "latest").is_file() and (run / "train_config.json").is_file()
    r = _torchrun(run)
    out = r.stdout + r.stderr
    assert r.returncode != 0
    assert out.count(f"dexplore-train: error: {run} already holds a run") == 2, out[-3000:]  # both ranks
