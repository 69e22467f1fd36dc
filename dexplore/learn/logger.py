"""Run logging on rank 0: metrics.jsonl (one JSON object per iteration), TensorBoard, a
tqdm progress bar."""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

from dexplore.learn.errors import CheckpointError

METRICS_FILE = "metrics.jsonl"


def _json_value(v):
    # JSON has no NaN/inf: write null so every line stays parseable by strict readers.
    return None if isinstance(v, float) and not math.isfinite(v) else v


def count_lines(path: Path) -> int:
    if not path.is_file():
        return 0
    with open(path, "rb") as f:
        return sum(1 for _ in f)


def truncate_lines(path: Path, num_lines: int) -> None:
    """Keep the first num_lines lines of path (drops what a killed run wrote after its
    last checkpoint, including a torn last line)."""
    if not path.is_file():
        if num_lines:
            raise CheckpointError(f"{path}: missing, but the checkpoint recorded {num_lines} metric lines")
        return
    with open(path, "rb") as f:
        lines = f.readlines()
    if len(lines) < num_lines:
        raise CheckpointError(f"{path}: has {len(lines)} lines, the checkpoint recorded {num_lines}")
    with open(path, "wb") as f:
        f.writelines(lines[:num_lines])
        f.flush()
        os.fsync(f.fileno())


def eta_s(elapsed_s: float, done: int, remaining: int, time_budget_s: float | None) -> float:
    """Seconds left: the remaining iterations at the mean iteration time so far, capped by what
    is left of the time budget (when there is one)."""
    eta = remaining * elapsed_s / max(done, 1)
    if time_budget_s is not None:
        eta = min(eta, max(time_budget_s - elapsed_s, 0.0))
    return max(eta, 0.0)


def bar_number(value, spec: str) -> str:
    """A progress-bar figure: ``format(value, spec)``, or "-" when there is none yet (NaN, as
    the mean return and success rate are until an episode ends)."""
    return format(value, spec) if value is not None and math.isfinite(value) else "-"


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60:02d}:{s % 60:02d}"


class RunLogger:
    """Appends metrics to run_dir/metrics.jsonl and TensorBoard; shows a progress bar (its ETA
    respects a time budget, see :meth:`start_session`)."""

    def __init__(self, run_dir: str | Path, total_iterations: int | None, start_iteration: int,
                 tensorboard: bool = True, progress_bar: bool = True, purge_step: int | None = None):
        self.path = Path(run_dir) / METRICS_FILE
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.lines = count_lines(self.path)
        """Lines in metrics.jsonl (the checkpoint records it, so resume can truncate)."""
        self._file = open(self.path, "a", encoding="utf-8")
        self._writer = None
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError as e:  # an image without the tensorboard package: keep training
                import warnings

                warnings.warn(f"TensorBoard logging is off ({e}); metrics.jsonl is still written", stacklevel=2)
            else:
                # purge_step drops events a killed run logged after its last checkpoint.
                self._writer = SummaryWriter(str(Path(run_dir) / "tensorboard"), purge_step=purge_step)
        self._bar = None
        if progress_bar:
            from tqdm import tqdm

            self._bar = tqdm(total=total_iterations, initial=start_iteration, unit="it", dynamic_ncols=True,
                             bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]")
        self.total_iterations = total_iterations
        self.start_session(start_iteration)

    def start_session(self, iteration: int, time_budget_s: float | None = None) -> None:
        """A (re)started learn() call at ``iteration``: the ETA counts from now, within the budget."""
        self._t0, self._it0, self._budget = time.monotonic(), int(iteration), time_budget_s
        self.eta = None

    def log(self, metrics: dict) -> None:
        """metrics: 'iteration' (int) plus scalar floats; keys with '/' group in TensorBoard."""
        self._file.write(json.dumps({k: _json_value(v) for k, v in metrics.items()}) + "\n")
        self._file.flush()
        self.lines += 1
        step = int(metrics["iteration"])
        remaining = 0 if self.total_iterations is None else max(self.total_iterations - step, 0)
        self.eta = eta_s(time.monotonic() - self._t0, step - self._it0, remaining, self._budget)
        if self._writer is not None:
            for k, v in metrics.items():
                if k != "iteration" and isinstance(v, (int, float)) and math.isfinite(v):
                    self._writer.add_scalar(k if "/" in k else f"train/{k}", v, step)
        if self._bar is not None:
            post = {"reward": bar_number(metrics.get("mean_episode_return"), ".3g"),
                    "steps/s": bar_number(metrics.get("env_steps_per_s", 0.0), ".3g")}
            if "success_rate" in metrics:
                post = {"success": bar_number(metrics["success_rate"], ".3f"), **post}
            post["eta"] = _clock(self.eta)
            self._bar.set_postfix(post, refresh=False)
            self._bar.update(1)

    def sync(self) -> None:
        """Make everything logged so far durable (called before a checkpoint records lines)."""
        self._file.flush()
        os.fsync(self._file.fileno())
        if self._writer is not None:
            self._writer.flush()

    def close(self) -> None:
        self.sync()
        self._file.close()
        if self._writer is not None:
            self._writer.close()
        if self._bar is not None:
            self._bar.close()
