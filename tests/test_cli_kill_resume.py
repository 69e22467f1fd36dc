"""A `dexplore-train` run killed with SIGKILL resumes from its last checkpoint: the metrics
continue from the checkpoint's iteration (lines written after it are dropped) and the run
reaches its planned total."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

ARGS = ["--preset", "quickstart", "--world-count", "2", "--max-sequences", "1", "--runner.save-interval", "2",
        "--runner.no-progress-bar", "--no-evaluate", "--ppo.num-steps-per-env", "4", "--sim.substeps", "2"]


def _iterations(run):
    path = run / "metrics.jsonl"
    if not path.is_file():
        return []
    return [json.loads(x)["iteration"] for x in path.read_text().splitlines() if x.strip()]


def test_sigkill_then_resume(tmp_path):
    run = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "dexplore.cli.train", *ARGS, "--iterations", "200",
                             "--run-dir", str(run)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))
    try:
        deadline = time.time() + 300
        while time.time() < deadline and proc.poll() is None:
            its = _iterations(run)
            if (run / "checkpoints" / "latest").is_file() and len(its) >= 3:
                break
            time.sleep(0.2)
        assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    saved = int((run / "checkpoints" / "latest").read_text().strip().split("_")[1].split(".")[0])
    assert saved >= 2 and saved % 2 == 0
    target = saved + 3
    out = subprocess.run([sys.executable, "-m", "dexplore.cli.train", "--resume", str(run), "--iterations",
                          str(target), "--no-evaluate"], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert f"resumed at iteration {saved}" in out.stdout
    assert _iterations(run) == list(range(1, target + 1))
    assert (run / "checkpoints" / f"model_{target:06d}.pt").is_file()
