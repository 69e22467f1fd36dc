"""Training success against PPO iteration for the arms of this folder and the 2026-12-13 H200
420-s RSE run (the arms shared one H100, so iterations, not seconds, line them up):
    python experiments/results/h100-2026-12-21-defaults-ab/plot_by_iteration.py OUT.png"""

import gzip
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
ARMS = [
    ("new defaults (bounds loss, critic rate, return-RMS clip, per criterion), solo", HERE / "new_defaults"),
    ("old learner, per criterion", HERE / "ppo_old"),
    ("new learner, any criterion", HERE / "scope_any"),
    ("old learner, any criterion (now the defaults)", HERE / "both_old"),
    ("2026-12-13 H200 rse_it5_s1 (before the env fixes)", HERE.parent / "h200-2026-12-13-rse-to-840s" / "rse_it5_s1"),
]


def curve(folder: Path, key: str, window: int = 10):
    rows = [json.loads(x) for x in gzip.open(folder / "metrics.jsonl.gz", "rt")]
    it = np.array([r["iteration"] for r in rows])
    y = np.array([np.nan if r.get(key) is None else r[key] for r in rows], float) * 100.0
    y = np.where(np.isnan(y), 0.0, y)  # iterations before the first finished episode
    smooth = np.convolve(y, np.ones(window) / window, mode="valid")
    return it[window - 1:], smooth


def main(out: str) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharex=True)
    for label, folder in ARMS:
        for ax, key in zip(axes, ("env/success_rate", "env/success_from_frame_0")):
            x, y = curve(folder, key)
            ax.plot(x, y, label=label)
    axes[0].set_title("training success, all starts (%)")
    axes[1].set_title("training success from frame 0 (%)")
    for ax in axes:
        ax.set_xlabel("PPO iteration")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("RSE seed 1, Inspire, 4096 worlds, 5/5 solver iterations (mean of 10 iterations)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main(sys.argv[1])
