"""``dexplore-plot RUN``: turn a training run into PNGs.

- ``learning_curves.png``: success rate (also from frame 0) and episode return per iteration,
  each reward term (``Episode_Reward/<term>``), each termination cause
  (``Episode_Termination/<criterion>``), the critic's explained variance with the action std,
  and the adaptive learning rate, from ``metrics.jsonl``.
- ``scopes.png``: a per-frame heatmap of each RSE scope envelope (sequence x frame) and,
  under each, the failure ratio of its criterion (the share of finished rollouts through the
  frame that it ended), with the any-criterion ratio and the rollout counts in a last column;
  from the newest checkpoint, or from ``RUN/scopes.pt`` (the env's scope state alone, as
  ``export_scopes`` writes it) when the run folder has no checkpoint holding one (none, or only
  an exported policy, as a GPU run's ``run.tgz`` unpacks to).
- ``--at T [T ...]``: a table of the training curves at those times (seconds of training):
  per run, the success rate over all starts and from frame 0 and the mean episode length, each
  the mean of the last ``--window`` iterations finished by then, with the iteration count and
  env steps; printed, and written to ``success_at.json`` in the output folder. This is how
  runs of different lengths are set side by side at equal training time; a time after a run
  stopped reads "run ended at ... s" (no values) for that run.

A results folder may keep either file gzip-compressed (``metrics.jsonl.gz``, ``scopes.pt.gz``,
as `experiments/results/` does to keep the tree small); both are read the same way.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .errors import CliParser

__all__ = ["read_metrics", "plot_learning_curves", "plot_scopes", "failure_ratios", "plot_success_vs_time", "success_at",
           "format_success_at", "export_scopes", "main"]

SCOPES_FILE = "scopes.pt"
METRICS_FILE = "metrics.jsonl"


def _run_file(run_dir: Path, name: str) -> Path | None:
    """``run_dir/name``, or else its gzip-compressed ``name.gz``; None when neither is there."""
    for path in (Path(run_dir) / name, Path(run_dir) / f"{name}.gz"):
        if path.is_file():
            return path
    return None


def _read_bytes(path: Path) -> bytes:
    import gzip

    if path.suffix != ".gz":
        return path.read_bytes()
    try:
        return gzip.decompress(path.read_bytes())
    except (OSError, EOFError) as e:
        raise ValueError(f"{path}: not a readable gzip file ({e})") from e


def _checkpoint_scopes(ckpt: Path) -> dict | None:
    """The env's scope state (rank 0) saved in a training checkpoint; None for a checkpoint
    that holds none (a policy exported by ``dexplore.learn.policy_file.export_policy``, as a GPU
    run's ``run.tgz`` carries)."""
    from dexplore.learn.checkpoint import load_checkpoint

    ck = load_checkpoint(ckpt)
    try:
        return ck["per_rank"][0]["extra_state"]["env"]["scopes"]
    except (KeyError, IndexError, TypeError):
        return None


def export_scopes(run_dir: Path, out: Path) -> Path:
    """Write the scope state of a run's newest checkpoint alone to ``out`` (kilobytes, where a
    checkpoint of the paper's networks is tens of megabytes)."""
    import torch

    from dexplore.learn.checkpoint import latest_checkpoint

    ckpt = latest_checkpoint(Path(run_dir) / "checkpoints")
    if ckpt is None:
        raise FileNotFoundError(f"{run_dir}: no checkpoint to export scopes from")
    scopes = _checkpoint_scopes(ckpt)
    if scopes is None:
        raise ValueError(f"{ckpt}: holds no scope state (a policy-only checkpoint?)")
    torch.save(scopes, out)
    return Path(out)


def read_metrics(run_dir: Path) -> list[dict]:
    """The rows of ``run_dir/metrics.jsonl`` (or ``metrics.jsonl.gz``), one dict per iteration."""
    path = _run_file(run_dir, METRICS_FILE)
    if path is None:
        raise FileNotFoundError(f"{Path(run_dir) / METRICS_FILE}: no {METRICS_FILE} (or .gz) in this run folder")
    rows = []
    for i, line in enumerate(_read_bytes(path).decode().splitlines()):
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}:{i + 1}: not a JSON line: {e}") from e
    return rows


def _series(rows: list[dict], key: str) -> tuple[np.ndarray, np.ndarray]:
    x = [r.get("iteration", i) for i, r in enumerate(rows) if key in r]
    y = [np.nan if r[key] is None else r[key] for r in rows if key in r]
    return np.asarray(x), np.asarray(y, dtype=float)


def _find(rows: list[dict], *candidates: str) -> str | None:
    for c in candidates:
        if any(c in r for r in rows):
            return c
    return None


def plot_learning_curves(rows: list[dict], out: Path, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = sorted({k for r in rows for k in r})
    reward_terms = [k for k in keys if "Episode_Reward/" in k]
    term_causes = [k for k in keys if "Episode_Termination/" in k]
    fig, axes = plt.subplots(3, 2, figsize=(12, 11))
    panels = [
        (axes[0, 0], [_find(rows, "success_rate", "env/success_rate"), _find(rows, "env/success_from_frame_0")],
         "success rate (episodes reaching the end)"),
        (axes[0, 1], [_find(rows, "mean_episode_return", "mean_reward")], "mean episode return"),
        (axes[1, 0], reward_terms, "reward terms (per step)"),
        (axes[1, 1], term_causes, "termination causes (rate)"),
        (axes[2, 0], [_find(rows, "value_explained_variance"), _find(rows, "action_std")],
         "critic: explained variance of the returns; action std"),
        (axes[2, 1], [_find(rows, "learning_rate")], "learning rate (adaptive)"),
    ]
    if _find(rows, "learning_rate"):
        axes[2, 1].set_yscale("log")
    for ax, ks, name in panels:
        for k in ks:
            if k is None:
                continue
            x, y = _series(rows, k)
            ax.plot(x, y, label=k.split("/")[-1])
        ax.set_title(name)
        ax.set_xlabel("iteration")
        ax.grid(alpha=0.3)
        if len([k for k in ks if k]) > 1:
            ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def success_axis_top(peak: float) -> float:
    """Top of the success axis: 1 once a curve passes 0.4, else the peak plus a quarter rounded
    up to 0.05 (at least 0.05), so that runs at a few percent stay readable."""
    if peak > 0.4:
        return 1.0
    return max(0.05, float(np.ceil(peak * 1.25 * 20.0 - 1e-9)) / 20.0)


def resume_times(rows: list[dict]) -> list[float]:
    """Training times [s] at which a run was resumed (the rows the runner marks "resumed")."""
    return [float(r["time_s"]) for r in rows if r.get("resumed") and r.get("time_s") is not None]


def plot_success_vs_time(runs: dict[str, list[dict]], out: Path) -> Path:
    """Success rate (episodes reaching the end of their reference) against wall time, one line
    per run (e.g. RSE vs w/o RSE), and dashed the same for the episodes that started at frame 0
    where a run logged it; a dotted vertical line in the run's colour where it was resumed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    peak = 0.0
    for label, rows in runs.items():
        timed = [r for r in rows if "time_s" in r]
        column = lambda key: [np.nan if r.get(key) is None else r[key] for r in timed]
        t = [r["time_s"] / 60.0 for r in timed]
        ys = [column("success_rate")]
        line = ax.plot(t, ys[0], label=label)[0]
        if any(r.get("env/success_from_frame_0") is not None for r in rows):
            # episodes that started at frame 0, as the evaluation's rollouts do (dashed, same colour)
            ys.append(column("env/success_from_frame_0"))
            ax.plot(t, ys[1], linestyle="--", color=line.get_color(), label=f"{label}, from frame 0")
        for i, when in enumerate(resume_times(rows)):
            ax.axvline(when / 60.0, linestyle=":", color=line.get_color(), label=f"{label}, resumed" if i == 0 else None)
        for y in ys:
            if np.isfinite(y).any():
                peak = max(peak, float(np.nanmax(y)))
    ax.set_xlabel("training time [min]")
    ax.set_ylabel("success rate")
    ax.set_ylim(0, success_axis_top(peak))
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


AT_COLUMNS = (("success", "success_rate"), ("from_frame_0", "env/success_from_frame_0"),
              ("episode_length", "mean_episode_length"))
"""(name in the result, key in ``metrics.jsonl``) of the columns ``success_at`` averages."""


def success_at(rows: list[dict], times: list[float], window: int = 10) -> list[dict | None]:
    """The training curves of one run at the given training times [s].

    For each time t, the iterations finished by t (``time_s <= t``) are taken, and the last
    ``window`` of them averaged: ``success``, ``from_frame_0`` and ``episode_length`` (None where
    the run logged no value). ``iteration``, ``env_steps`` and ``time_s`` are the last such
    iteration's. None for a time before the first iteration finished. A time after the run had
    stopped (later than its last iteration's end by more than that iteration took) gives
    ``{"ended_at_s": <last time_s>}`` alone: the run has no value there, and repeating its last
    one would set a stopped run beside one still training as if both had run that long. Rows
    without a ``time_s`` (none in a ``dexplore-train`` run) are skipped.
    """
    if window < 1:
        raise ValueError(f"success_at: window must be at least 1, got {window}")
    timed = [r for r in rows if r.get("time_s") is not None]
    end = grace = 0.0  # the run's last iteration's end, and how long that iteration took
    if timed:
        end = float(timed[-1]["time_s"])
        took = timed[-1].get("iteration_time_s")
        if took is None:
            took = end - float(timed[-2]["time_s"]) if len(timed) > 1 else 0.0
        grace = max(float(took), 0.0)
    out: list[dict | None] = []
    for t in times:
        done = [r for r in timed if r["time_s"] <= t]
        if not done:
            out.append(None)
            continue
        if t > end + grace:
            out.append({"ended_at_s": end})
            continue
        last = done[-window:]
        entry: dict = {"time_s": float(done[-1]["time_s"]), "iteration": done[-1].get("iteration"),
                       "env_steps": done[-1].get("env_steps")}
        for name, key in AT_COLUMNS:
            values = [r[key] for r in last if r.get(key) is not None]
            entry[name] = float(np.mean(values)) if values else None
        out.append(entry)
    return out


def format_success_at(runs: dict[str, list[dict | None]], times: list[float]) -> str:
    """A markdown table of ``success_at`` results: one row per run and time."""
    pct = lambda v: "-" if v is None else f"{100.0 * v:.1f} %"
    lines = ["| run | at [s] | success (all starts) | from frame 0 | episode length | iteration | env steps |",
             "|---|---|---|---|---|---|---|"]
    for label, entries in runs.items():
        for t, e in zip(times, entries):
            if e is None:
                lines.append(f"| {label} | {t:g} | no iteration yet | - | - | - | - |")
                continue
            if "ended_at_s" in e:
                lines.append(f"| {label} | {t:g} | run ended at {e['ended_at_s']:.0f} s | - | - | - | - |")
                continue
            length = "-" if e["episode_length"] is None else f"{e['episode_length']:.1f}"
            steps = "-" if e["env_steps"] is None else f"{e['env_steps'] / 1e6:.1f}M"
            lines.append(f"| {label} | {t:g} | {pct(e['success'])} | {pct(e['from_frame_0'])} | {length} | "
                         f"{e['iteration']} | {steps} |")
    return "\n".join(lines)


def failure_ratios(scopes: dict) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """From a scope state: (per-criterion failure ratio (S, F, 5), any-criterion failure ratio
    (S, F), finished rollouts N_total (S, F)), the ratios N_fail / N_total of the rollouts that
    visited each frame, NaN where none did. A state written before the per-criterion counts
    (``rollouts`` (S, F, 2)) gives None for the first; one without rollout counts, None for all."""
    if "rollouts" not in scopes:
        return None, None, None
    r = scopes["rollouts"].cpu().numpy().astype(np.float64)
    total = r[..., 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(total[..., None] > 0, r[..., 1:] / total[..., None], np.nan)
    return (ratio[..., 1:6] if r.shape[-1] >= 7 else None), ratio[..., 0], total


def plot_scopes(kappa: np.ndarray, lengths: np.ndarray, names: list[str], out: Path, criteria: list[str],
                ratios: tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None] = (None, None, None),
                rule: str = "") -> Path:
    """kappa: (S, F, C) envelopes; lengths: (S,) frames per sequence (frames past a
    sequence's end are masked). With ``ratios`` (see :func:`failure_ratios`), a second row shows
    each criterion's failure ratio under its envelope, and a last column the any-criterion ratio
    and the finished rollouts per frame; ``rule`` (the state's ``failure_ratio``) names which ratio
    set the envelopes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s, f, c = kappa.shape
    per, anyr, total = ratios
    rows, cols = (2, c + 1) if anyr is not None else (1, c)
    mask = np.arange(f)[None, :] >= np.asarray(lengths)[:, None]
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, rows * max(3.0, 0.22 * s + 1.5)), squeeze=False)

    def panel(ax, data, title, first, **kw):
        im = ax.imshow(np.ma.array(data, mask=mask | ~np.isfinite(data)), aspect="auto", interpolation="nearest", **kw)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("reference frame")
        if first:
            ax.set_yticks(range(s))
            ax.set_yticklabels(names, fontsize=6)
        else:
            ax.set_yticks([])
        fig.colorbar(im, ax=ax, fraction=0.046)

    for j in range(c):
        panel(axes[0, j], kappa[:, :, j], f"envelope: {criteria[j]}", j == 0, cmap="viridis")
    if anyr is not None:
        unit = dict(cmap="magma", vmin=0.0, vmax=1.0)
        panel(axes[0, c], anyr, "failed rollouts: any criterion" + (" (sets every envelope)" if rule == "any" else ""),
              False, **unit)
        for j in range(c):
            if per is not None:
                panel(axes[1, j], per[:, :, j], f"failed rollouts: {criteria[j]}"
                      + (" (sets its envelope)" if rule == "per_criterion" else ""), j == 0, **unit)
            else:
                axes[1, j].axis("off")
                axes[1, j].text(0.5, 0.5, "per-criterion counts\nnot in this state", ha="center", va="center")
        panel(axes[1, c], total, "finished rollouts N_total", False, cmap="cividis")
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _read_scopes_file(run_dir: Path) -> dict | None:
    """``run_dir/scopes.pt`` (or ``.gz``) as ``export_scopes`` wrote it; None when absent.
    EvalInputError naming the file when it is not a scope state."""
    path = _run_file(run_dir, SCOPES_FILE)
    if path is None:
        return None
    import io

    import torch

    from dexplore.eval.errors import EvalInputError

    try:
        scopes = torch.load(io.BytesIO(_read_bytes(path)), map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 (truncated, not a torch file, unsafe pickle...)
        raise EvalInputError(f"{path}: not a readable scope state ({type(e).__name__}: {e})") from e
    missing = [k for k in ("kappa", "lengths", "sequence_names", "criteria")
               if not isinstance(scopes, dict) or k not in scopes]
    if missing:
        raise EvalInputError(f"{path}: not a scope state (missing {missing})")
    return scopes


def main(argv: list[str] | None = None) -> int:
    from .errors import run_cli

    return run_cli("dexplore-plot", lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    from dexplore.learn.errors import RunFolderError

    p = CliParser(prog="dexplore-plot", description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, help="run folder (holds metrics.jsonl and checkpoints/)")
    p.add_argument("--compare", type=Path, nargs="*", default=(),
                   help="more run folders: also plot success against time for RUN and these")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: RUN/plots)")
    p.add_argument("--at", type=float, nargs="+", default=None, metavar="T",
                   help="also print the training curves of RUN (and --compare) at these training times [s], "
                        "and write them to success_at.json")
    p.add_argument("--window", type=int, default=10,
                   help="iterations averaged for --at (the last this many finished by each time)")
    a = p.parse_args(argv)
    if a.at is not None and (a.window < 1 or any(t < 0 for t in a.at)):
        p.error(f"--at wants times >= 0 and --window at least 1, got {a.at} and {a.window}")
    out = a.out or a.run / "plots"
    try:  # every run's metrics are read (once) before any plot is written
        rows = read_metrics(a.run)
        others = {r.name: read_metrics(r) for r in a.compare}
    except (FileNotFoundError, ValueError) as e:
        raise RunFolderError(str(e)) from e
    from dexplore.learn.checkpoint import latest_checkpoint

    ckpt = latest_checkpoint(a.run / "checkpoints")  # the scope state too is read before any plot is written
    scopes = _checkpoint_scopes(ckpt) if ckpt is not None else None
    if scopes is None:
        scopes = _read_scopes_file(a.run)
    out.mkdir(parents=True, exist_ok=True)
    runs = {a.run.name: rows, **others}
    if a.at is not None:
        at = {label: success_at(r, a.at, a.window) for label, r in runs.items()}
        print(format_success_at(at, a.at))
        (out / "success_at.json").write_text(
            json.dumps({"times_s": a.at, "window": a.window, "runs": at}, indent=1) + "\n")
    if a.compare:
        print(plot_success_vs_time(runs, out / "success_vs_time.png"))
    print(plot_learning_curves(rows, out / "learning_curves.png", title=a.run.name))
    if scopes is None:
        held = "no checkpoint" if ckpt is None else f"no scope state in {ckpt.name}"
        print(f"{held} and no {SCOPES_FILE} (or .gz) in {a.run}: skipped the scope heatmap")
        return 0
    kappa = scopes["kappa"].cpu().numpy()
    print(
        plot_scopes(
            kappa, scopes["lengths"].cpu().numpy(), list(scopes["sequence_names"]), out / "scopes.png",
            list(scopes["criteria"]), failure_ratios(scopes), str(scopes.get("failure_ratio", "any")),
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
