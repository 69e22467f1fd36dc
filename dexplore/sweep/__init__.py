"""Experiment sweeps: grids over training configs x seeds, run locally as subprocesses."""

from .runner import collect_results, results_markdown, run_sweep, write_results
from .spec import SweepError, SweepRun, SweepSpec, find_sweep, load_sweep

__all__ = [
    "SweepError", "SweepRun", "SweepSpec", "find_sweep", "load_sweep",
    "collect_results", "results_markdown", "run_sweep", "write_results",
]
