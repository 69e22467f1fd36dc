"""Execute a sweep's runs as ``dexplore-train`` subprocesses and collect their results.

Runs go several at once (``jobs``), each pinned to one device from ``devices``
round-robin. An interrupted sweep continues where it stopped: a run whose folder holds its
evaluation summary is not run again, an unfinished one resumes from its latest checkpoint
(or starts over if it wrote none). Each run's output goes to ``<run>/stdout.log``.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from .spec import SweepRun, SweepSpec

__all__ = ["RunOutcome", "run_sweep", "pending_trials", "trial_command", "collect_results", "results_markdown"]

SUMMARY = Path("eval") / "summary.json"


@dataclass(frozen=True)
class RunOutcome:
    run: SweepRun
    run_dir: Path
    returncode: int
    seconds: float
    skipped: bool


def trial_command(run: SweepRun, run_dir: Path, device: str | None) -> list[str]:
    """The run's ``dexplore-train`` command. A folder left by an unfinished attempt (no summary)
    is resumed from its latest checkpoint, or started over (``--overwrite``) if it has none."""
    from dexplore.learn.run_folder import held_run

    if (run_dir / "checkpoints" / "latest").is_file():
        where = ["--resume", str(run_dir)]
    elif held_run(run_dir):
        where = ["--run-dir", str(run_dir), "--overwrite"]
    else:
        where = ["--run-dir", str(run_dir)]
    cmd = [sys.executable, "-m", "dexplore.cli.train", *run.args, *where]
    if device:
        cmd += ["--device", device]
    return cmd


def pending_trials(spec: SweepSpec, out_dir: Path) -> tuple[list[tuple[SweepRun, Path]], list[RunOutcome]]:
    """The runs of ``spec`` still to run (with their folders under ``out_dir``), and the
    outcomes of those already finished (their folder holds the evaluation summary), which are
    skipped. Both backends use it, so a sweep continues the same way on either."""
    todo, skipped = [], []
    for run in spec.runs():
        run_dir = Path(out_dir) / run.name
        if (run_dir / SUMMARY).is_file():
            skipped.append(RunOutcome(run, run_dir, 0, 0.0, skipped=True))
        else:
            todo.append((run, run_dir))
    return todo, skipped


def run_sweep(
    spec: SweepSpec, out_dir: Path, *, jobs: int = 1, devices: list[str] | None = None, dry_run: bool = False
) -> list[RunOutcome]:
    """Run every run of ``spec`` under ``out_dir/<run name>``; returns their outcomes."""
    out_dir = Path(out_dir)
    devices = devices or [None]
    if dry_run:  # prints only: writes no folder
        for i, run in enumerate(spec.runs()):
            print(" ".join(trial_command(run, out_dir / run.name, devices[i % len(devices)])))
        return []
    out_dir.mkdir(parents=True, exist_ok=True)
    todo, outcomes = pending_trials(spec, out_dir)
    pending = list(enumerate(todo))
    active: list[tuple[subprocess.Popen, SweepRun, Path, float, object]] = []
    while pending or active:
        while pending and len(active) < max(1, jobs):
            i, (run, run_dir) = pending.pop(0)
            cmd = trial_command(run, run_dir, devices[i % len(devices)])
            run_dir.mkdir(parents=True, exist_ok=True)
            log = open(run_dir / "stdout.log", "ab")
            env = dict(os.environ, PYTHONUNBUFFERED="1")
            proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
            active.append((proc, run, run_dir, time.time(), log))
        still = []
        for proc, run, run_dir, t0, log in active:
            if proc.poll() is None:
                still.append((proc, run, run_dir, t0, log))
                continue
            log.close()
            outcomes.append(RunOutcome(run, run_dir, proc.returncode, time.time() - t0, skipped=False))
            status = "ok" if proc.returncode == 0 else f"FAILED (exit {proc.returncode}, see {run_dir / 'stdout.log'})"
            print(f"[sweep] {run.name}: {status}", flush=True)
        active = still
        if active:
            time.sleep(0.5)
    return outcomes


def collect_results(spec: SweepSpec, out_dir: Path) -> list[dict]:
    """One row per run: its grid values, seed and evaluation summary (missing runs marked)."""
    rows = []
    for run in spec.runs():
        row = {"run": run.name, **{k: v for k, v in run.overrides.items()}, "seed": run.seed}
        path = Path(out_dir) / run.name / SUMMARY
        if path.is_file():
            summary = json.loads(path.read_text())
            for split, metrics in summary.get("splits", {}).items():
                for k, v in metrics.items():
                    row[f"{split}/{k}"] = v
            row["status"] = "done"
        else:
            row["status"] = "missing"
        rows.append(row)
    return rows


def results_markdown(rows: list[dict]) -> str:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]

    def fmt(v):
        return f"{v:.3f}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(fmt(r.get(k, "")) for k in keys) + " |" for r in rows]
    return "\n".join(lines)


def write_results(rows: list[dict], out_dir: Path) -> None:
    out_dir = Path(out_dir)
    (out_dir / "results.json").write_text(json.dumps(rows, indent=2))
    (out_dir / "results.md").write_text(results_markdown(rows) + "\n")
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(out_dir / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
