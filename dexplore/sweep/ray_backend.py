"""Run a sweep's trials on a Ray cluster: one ``dexplore-train`` subprocess per Ray task.

Each trial is the command the local backend runs (``runner.trial_command``: a finished run is
skipped, an unfinished one resumed from its latest checkpoint), executed on whichever node
Ray places it, with ``gpus_per_trial`` GPUs (Ray sets ``CUDA_VISIBLE_DEVICES``, so the trial
trains on ``cuda:0`` of what it was given) and ``cpus_per_trial`` CPUs. Trials write into
``out_dir/<run name>`` as with the local backend, so ``out_dir`` must be a folder every node
sees (a shared filesystem); the results table is then collected from those folders by the
same code as a local sweep's, and is the same table.

``address`` is a running cluster's address (``ray start --head`` prints it; "auto" joins the
cluster of this machine); without one a local Ray instance is started for the sweep and shut
down after it.
"""

from __future__ import annotations

import os
import socket
import subprocess
import time
from pathlib import Path

from .runner import RunOutcome, pending_trials, trial_command
from .spec import SweepError, SweepSpec

__all__ = ["run_sweep_ray"]


def _import_ray():
    try:
        import ray
    except ImportError as e:
        raise SweepError("--backend ray needs the `ray` package: pip install 'dexplore[ray]'") from e
    return ray


# Ray sets these in its workers (to the task's CPU count); a trial gets the driver's values
# instead, as a local trial would, since torch's thread count changes its float sums.
_THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def _trial(cmd: list[str], run_dir: str, threads: dict[str, str | None]) -> tuple[int, float, str]:
    """Runs one trial's command on the node Ray chose; its output goes to ``run_dir/stdout.log``.
    ``threads`` holds the driver's thread variables (None: unset). Returns (exit code, seconds,
    host name)."""
    t0 = time.time()
    Path(run_dir).mkdir(parents=True, exist_ok=True)
    with open(Path(run_dir) / "stdout.log", "ab") as log:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        for k, v in threads.items():
            if v is None:
                env.pop(k, None)
            else:
                env[k] = v
        rc = subprocess.call(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
    return rc, time.time() - t0, socket.gethostname()


def run_sweep_ray(spec: SweepSpec, out_dir: Path, *, address: str | None = None, gpus_per_trial: float | None = None,
                  cpus_per_trial: float = 1.0, dry_run: bool = False) -> list[RunOutcome]:
    """Runs every trial of ``spec`` as a Ray task, all submitted at once (Ray queues what the
    cluster cannot hold yet); returns their outcomes in the order they finished.

    ``gpus_per_trial`` defaults to 1 on a cluster with GPUs and 0 on one without. Trials with
    no GPU keep ``dexplore-train``'s own ``--device`` (a sweep's ``args`` may set it)."""
    if cpus_per_trial <= 0:
        raise SweepError(f"--cpus-per-trial must be > 0, got {cpus_per_trial}")
    if gpus_per_trial is not None and gpus_per_trial < 0:
        raise SweepError(f"--gpus-per-trial must be >= 0, got {gpus_per_trial}")
    out_dir = Path(out_dir).resolve()
    todo, outcomes = pending_trials(spec, out_dir)
    if dry_run:
        for run, run_dir in todo:
            print(" ".join(trial_command(run, run_dir, "cuda:0" if gpus_per_trial else None)))
        return outcomes
    if not todo:
        return outcomes
    ray = _import_ray()
    started_here = not ray.is_initialized()
    if started_here:
        try:
            if address:
                ray.init(address=address, log_to_driver=False)
            else:
                ray.init(include_dashboard=False, log_to_driver=False)
        except Exception as e:  # ray raises ConnectionError, RuntimeError, ValueError by cause
            where = f"the Ray cluster at {address!r}" if address else "a local Ray instance"
            raise SweepError(f"cannot start or join {where}: {e}".splitlines()[0]) from e
    try:
        if gpus_per_trial is None:
            gpus_per_trial = 1.0 if ray.cluster_resources().get("GPU", 0) >= 1 else 0.0
        device = "cuda:0" if gpus_per_trial > 0 else None
        task = ray.remote(_trial).options(num_cpus=cpus_per_trial, num_gpus=gpus_per_trial, max_retries=0)
        threads = {k: os.environ.get(k) for k in _THREAD_VARS}
        refs = {}
        for run, run_dir in todo:
            run_dir.mkdir(parents=True, exist_ok=True)
            refs[task.remote(trial_command(run, run_dir, device), str(run_dir), threads)] = (run, run_dir)
        waiting = list(refs)
        while waiting:
            done, waiting = ray.wait(waiting, num_returns=1)
            run, run_dir = refs[done[0]]
            rc, seconds, host = ray.get(done[0])
            outcomes.append(RunOutcome(run, run_dir, rc, seconds, skipped=False))
            status = "ok" if rc == 0 else f"FAILED (exit {rc}, see {run_dir / 'stdout.log'})"
            print(f"[sweep] {run.name} on {host}: {status}", flush=True)
    finally:
        if started_here:
            ray.shutdown()
    return outcomes
