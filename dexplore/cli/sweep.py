"""``dexplore-sweep EXPERIMENT``: run a sweep from ``experiments/sweeps`` (or a TOML path).

Each grid point x seed becomes a ``dexplore-train`` run under ``--out/<name>/<run>``,
executed as subprocesses (``--jobs`` at once, spread over ``--devices``), or with
``--backend ray`` as tasks on a Ray cluster (one trial per GPU; ``--ray-address`` joins a
running cluster, whose nodes must all see ``--out``); finished runs are skipped, so an
interrupted sweep continues on either backend. The collected evaluation results are
written as ``results.{md,csv,json}`` and printed.
"""

from __future__ import annotations

import sys
from pathlib import Path

from .errors import CliParser

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    from .errors import run_cli

    return run_cli("dexplore-sweep", lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    from dexplore.sweep import collect_results, load_sweep, results_markdown, run_sweep, write_results

    p = CliParser(prog="dexplore-sweep", description=(__doc__ or "").splitlines()[0],
                  usage="dexplore-sweep [options] experiment [-- dexplore-train arguments for every run]")
    p.add_argument("experiment", help="sweep name in experiments/sweeps, or a .toml path")
    p.add_argument("--out", type=Path, default=Path("runs") / "sweeps", help="parent folder of the sweep's runs")
    p.add_argument("--jobs", type=int, default=1, help="runs at once")
    p.add_argument("--devices", nargs="*", default=None, help="devices dealt round-robin (e.g. cuda:0 cuda:1)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local: subprocesses on this machine; ray: tasks on a Ray cluster")
    p.add_argument("--ray-address", default=None,
                   help="address of a running Ray cluster (default: start a local one for the sweep)")
    p.add_argument("--gpus-per-trial", type=float, default=None,
                   help="Ray GPUs per trial (default: 1 on a cluster with GPUs, else 0)")
    p.add_argument("--cpus-per-trial", type=float, default=1.0, help="Ray CPUs per trial")
    p.add_argument("--dry-run", action="store_true", help="print the commands only")
    p.add_argument("--collect-only", action="store_true", help="only collect existing results")
    # split at "--" by hand: a REMAINDER positional would swallow the options written after the
    # experiment's name (`dexplore-sweep rse_ablation --jobs 2`) and hand them to dexplore-train
    argv = list(sys.argv[1:] if argv is None else argv)
    cut = argv.index("--") if "--" in argv else len(argv)
    a = p.parse_args(argv[:cut])
    if a.jobs < 1 or a.cpus_per_trial <= 0 or (a.gpus_per_trial is not None and a.gpus_per_trial < 0):
        p.error(f"--jobs must be >= 1, --cpus-per-trial > 0 and --gpus-per-trial >= 0, got {a.jobs}, "
                f"{a.cpus_per_trial} and {a.gpus_per_trial}")
    if a.backend == "ray" and (a.jobs != 1 or a.devices):
        p.error("--jobs and --devices belong to the local backend; with --backend ray the cluster places trials "
                "(--gpus-per-trial, --cpus-per-trial)")
    if a.backend == "local" and (a.ray_address or a.gpus_per_trial is not None or a.cpus_per_trial != 1.0):
        p.error("--ray-address, --gpus-per-trial and --cpus-per-trial need --backend ray")
    spec = load_sweep(a.experiment)
    extra = argv[cut + 1:]
    if extra:
        from dataclasses import replace

        spec = replace(spec, args=spec.args + tuple(extra))
    out = a.out / spec.name
    if not a.collect_only:
        if a.backend == "ray":
            from dexplore.sweep.ray_backend import run_sweep_ray

            outcomes = run_sweep_ray(spec, out, address=a.ray_address, gpus_per_trial=a.gpus_per_trial,
                                     cpus_per_trial=a.cpus_per_trial, dry_run=a.dry_run)
        else:
            outcomes = run_sweep(spec, out, jobs=a.jobs, devices=a.devices, dry_run=a.dry_run)
        if a.dry_run:
            return 0
        failed = [o for o in outcomes if o.returncode != 0]
    else:
        failed = []
    rows = collect_results(spec, out)
    write_results(rows, out)
    print(results_markdown(rows))
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
