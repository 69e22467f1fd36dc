"""How many hand bodies touch the object in the failed rollouts of a trace_grasp.py trace.

    python failure_contacts.py RUN_NAME_trace.npz RUN_NAME_trace.csv

Both files come from one trace_grasp.py replay (the CSV gives each rollout's success, frames
played and ended_by). For each failed rollout: the phase it stopped
in (the reference's phases), the limit it broke, and the largest and mean number of hand
bodies touching the object from the reference's close phase until the rollout stopped.
"""
import csv
import sys

import numpy as np

from dexplore.data import load_corpus

trace = np.load(sys.argv[1])
with open(sys.argv[2]) as fh:
    table = list(csv.DictReader(fh))
F, C = trace["F"], trace["C"]
refs = {r.name: r for r in load_corpus().split("train").references}
missed = 0
for i, row in enumerate(table):
    if row["success"] == "True":
        continue
    ph, stop = refs[row["name"]].meta["phases"], int(row["frames_played"])
    phase = next((k for k, (a, b) in ph.items() if a <= stop < b), "end")
    sel = (F[:, i] >= ph["close"][0]) & (F[:, i] <= stop)
    most = int(C[sel, i].max()) if sel.any() else 0
    missed += most <= 1
    print(f"{row['name']:<16} {phase:<8} {row['ended_by']:<32} hand bodies on the object from the close: "
          f"at most {most}, mean {C[sel, i].mean() if sel.any() else 0:.1f}")
print(f"{missed} of {sum(r['success'] != 'True' for r in table)} failed rollouts never had more than one hand body on the object")
