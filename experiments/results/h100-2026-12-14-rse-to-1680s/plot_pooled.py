"""Pooled train success (dexplore-eval --repeats 4 on the CPU, 144 rollouts, +- standard error)
against training time, for the 5/5-solver seed-1 pair: RSE (sessions 20-22, 420-1680 s) and
w/o RSE (this session, 420 and 840 s). Reads the cpu_eval_repeats4 summaries of the results folders.

  python experiments/results/h100-2026-12-14-s22/plot_pooled.py --out docs/s22_pooled_vs_time.png
"""
import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

RES = Path(__file__).resolve().parents[1]
RUNS = {
    "RSE": [(420, "h200-2026-12-13-s20", "rse_it5_s1"), (840, "h200-2026-12-13-s20", "rse_it5_s1_840"),
            (1260, "h200-2026-12-14-s21", "rse_it5_s1_1260"), (1680, "h100-2026-12-14-s22", "rse_it5_s1_1680")],
    "w/o RSE": [(420, "h100-2026-12-14-s22", "norse_it5_s1"), (840, "h100-2026-12-14-s22", "norse_it5_s1_840")],
}

p = argparse.ArgumentParser()
p.add_argument("--out", type=Path, required=True)
a = p.parse_args()
fig, ax = plt.subplots(figsize=(7, 4.2))
table = {}
for label, points in RUNS.items():
    t, y, e = [], [], []
    for secs, folder, run in points:
        tr = json.loads((RES / folder / "cpu_eval_repeats4" / run / "summary.json").read_text())["splits"]["train"]
        t.append(secs / 60), y.append(tr["success_rate"]), e.append(tr["success_rate_sem"])
    table[label] = list(zip([s for s, _, _ in points], y, e))
    ax.errorbar(t, y, yerr=e, marker="o", capsize=3, label=label)
ax.axhline(80, color="gray", ls="--", lw=1)
ax.text(0.3, 81, "target: 80 % in 8 minutes", color="gray", fontsize=8)
ax.axvline(8, color="gray", ls=":", lw=1)  # the target's 8 minutes
ax.set_xlabel("training time [min] (420-s segments, resumed)")
ax.set_ylabel("train success, 4 rollouts per sequence [%]")
ax.set_ylim(0, 100)
ax.set_xlim(0, 30)
ax.grid(alpha=0.3)
ax.legend(loc="lower right")
ax.set_title("Inspire, 4096 worlds, seed 1, 5/5 solver iterations", fontsize=9)
fig.tight_layout()
fig.savefig(a.out, dpi=110)
for label, rows in table.items():
    print(label, ", ".join(f"{s} s: {y:.1f} +- {e:.1f} %" for s, y, e in rows))
