"""Step-to-step jitter of two policies' evaluation rollouts, from trace_grasp.py's traces.

    python action_jitter.py NAME=TRACE.npz[:SMOOTHING] ...

For each trace: the mean |a_t - a_(t-1)| of the policy's (raw) actions and of the applied
ones (the exponential moving average with the run's action_smoothing; 1 = the raw actions),
wrist channels 0-5 and finger channels apart; and, over the steps where three or more hand
bodies touch the object, the mean angle [rad] by which the object turns in the wrist frame
from one control step to the next (how much a held object rattles). Each rollout counts up to
its sequence's last frame (the trace repeats that frame after it).
"""
import sys

import numpy as np
from scipy.spatial.transform import Rotation as Rot

for arg in sys.argv[1:]:
    name, rest = arg.split("=", 1)
    path, _, alpha = rest.partition(":")
    alpha = float(alpha or 1.0)
    d = np.load(path)
    A, F, O, W, C = d["A"], d["F"], d["O"], d["W"], d["C"]
    steps, n, _ = A.shape
    applied = A.copy()
    for t in range(1, steps):
        applied[t] = alpha * A[t] + (1 - alpha) * applied[t - 1]
    # frames played: until the reference frame stops advancing (the last frame repeats)
    live = np.ones((steps, n), bool)
    live[1:] = F[1:] != F[:-1]
    live = np.cumprod(live, axis=0).astype(bool)
    both = live[1:] & live[:-1]

    def mean_step(x, cols, both=both):
        return float(np.abs(np.diff(x[:, :, cols], axis=0)).mean(-1)[both].mean())

    rel = [Rot.from_quat(W[t, :, 3:]).inv() * Rot.from_quat(O[t, :, 3:]) for t in range(steps)]
    turn = np.stack([(rel[t].inv() * rel[t + 1]).magnitude() for t in range(steps - 1)])
    held = both & (C[1:] >= 3) & (C[:-1] >= 3)
    print(f"{name}: smoothing {alpha}; mean |step change| raw wrist {mean_step(A, slice(0, 6)):.3f} "
          f"fingers {mean_step(A, slice(6, None)):.3f}; applied wrist {mean_step(applied, slice(0, 6)):.3f} "
          f"fingers {mean_step(applied, slice(6, None)):.3f}; held object turns {turn[held].mean():.3f} rad "
          f"per step (median {np.median(turn[held]):.3f}, {int(held.sum())} held steps)")
