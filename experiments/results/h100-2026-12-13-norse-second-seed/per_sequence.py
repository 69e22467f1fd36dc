"""Pooled successes per train sequence (of 4 rollouts, `dexplore-eval --repeats 4` on the CPU)
for the RSE / w/o-RSE pairs of seeds 0 and 1 and this session's `--sim.wrist-pos-scale 0.04`,
with the mean frame where the failed rollouts stop. Run from this folder:

    python per_sequence.py
"""
import collections, csv
from pathlib import Path

here = Path(__file__).parent
RUNS = {"RSE s1": "../h100-2026-12-13-s10/cpu_eval_repeats4/rse_seed1/train.csv",
        "w/o RSE s1": "cpu_eval_repeats4/norse_s1/train.csv",
        "RSE s0": "../h100-2026-12-13-s10/cpu_eval_repeats4/rse_seed0_s9/train.csv",
        "w/o RSE s0": "../h100-2026-12-13-s10/cpu_eval_repeats4/norse_seed0/train.csv",
        "RSE s0 wrist4": "cpu_eval_repeats4/rse_wrist4/train.csv"}
tab = collections.defaultdict(dict)
for k, p in RUNS.items():
    for r in csv.DictReader(open(here / p)):
        ok, stops = tab[r["name"]].setdefault(k, [0, []])
        tab[r["name"]][k][0] += r["success"] == "True"
        if r["success"] != "True":
            stops.append(int(r["frames_played"]))
print(f"{'sequence':<16}" + "".join(f"{k:>15}" for k in RUNS) + "   (successes of 4, mean frame where failures stop)")
for n in sorted(tab):
    cells = []
    for k in RUNS:
        ok, stops = tab[n][k]
        cells.append(f"{ok}/4" + (f" @{sum(stops) // len(stops)}" if stops else ""))
    print(f"{n:<16}" + "".join(f"{c:>15}" for c in cells))
print(f"{'total':<16}" + "".join(f"{sum(tab[n][k][0] for n in tab):>11}/144" for k in RUNS))
best = sum(max(tab[n][k][0] for k in RUNS) for n in tab)
print(f"best of the five per sequence: {best}/144 = {100 * best / 144:.1f} %; "
      f"sequences some policy solves at least 2 of 4 times: {sum(max(tab[n][k][0] for k in RUNS) >= 2 for n in tab)}/36")
