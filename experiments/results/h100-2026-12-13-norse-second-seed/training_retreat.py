"""Training-time failure rates at the first lift and the first retreat frame, from the scope
counts each run saved (`scopes.pt.gz`, `rollouts`: decayed counts of the finished training
rollouts that passed a frame, [..., 0] all and [..., 1] those that failed before the end).
Run from this folder:

    python training_retreat.py

The rates are each run's own: training ends an episode on that run's envelopes (RSE's adapt,
w/o RSE's are fixed at 12 cm / 8 cm / 1.0 rad / 12 cm / 1 contact), so they do not compare as
success criteria, only as how often training rollouts got through.
"""
import gzip, io
from pathlib import Path
import numpy as np
import torch
from dexplore.data.corpus import load_corpus

here = Path(__file__).parent
RUNS = {"RSE s1": "../h100-2026-12-13-s10/rse_seed1/scopes.pt.gz",
        "w/o RSE s1": "norse_s1/scopes.pt.gz",
        "RSE s0": "../h100-2026-12-13-s9/rse_smooth05/scopes.pt.gz",
        "w/o RSE s0": "../h100-2026-12-13-s10/norse_seed0/scopes.pt.gz",
        "RSE s0 wrist4": "rse_wrist4/scopes.pt.gz"}
GROUPS = {"cups": "cup_", "tubes": "toothpaste_", "bottles": "bottle_", "plates": "plate_"}
phases = {r.name: r.meta["phases"] for r in load_corpus().references}


def passed_failed(ro, idx):
    """Rollouts that passed the (sequence, frame) pairs of idx, and those of them that failed."""
    return sum(ro[i, f, 0] for i, f in idx), sum(ro[i, f, 1] for i, f in idx)


print(f"{'run':<14} {'first lift frame':>26} {'first retreat frame':>26}   failed at the retreat, by group")
for label, rel in RUNS.items():
    s = torch.load(io.BytesIO(gzip.decompress((here / rel).read_bytes())), weights_only=True)
    ro, names = s["rollouts"].numpy(), list(s["sequence_names"])
    cells = {}
    for phase in ("lift", "retreat"):
        tot, bad = passed_failed(ro, [(i, phases[n][phase][0]) for i, n in enumerate(names)])
        cells[phase] = f"{tot:9.0f} rollouts, {100 * bad / tot:4.1f} % fail"
    groups = []
    for g, pre in GROUPS.items():
        tot, bad = passed_failed(ro, [(i, phases[n]["retreat"][0]) for i, n in enumerate(names) if n.startswith(pre)])
        groups.append(f"{g} {100 * bad / tot:3.0f} %")
    print(f"{label:<14} {cells['lift']:>26} {cells['retreat']:>26}   " + ", ".join(groups))
