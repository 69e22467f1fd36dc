"""Can the Inspire's fingertips reach the object with the palm where the human's is?

    python reach.py [--hand inspire]

For each train sequence, at the reference frame where the lift starts (the human's grasp is
closed): the robot hand placed kinematically at the reference palm pose (the env's palm
initialization), the object at its reference pose, and every finger joint at the same
closure c of its range, q = q0 + c (upper - q0), for c = 0, 0.05, ..., 1 (no physics). For each
closure, the fingertips' distances to the object's surface (the env's own surface query;
under 0 inside). Prints, per sequence, the closure whose mean tip distance (negative counted
as 0) is smallest, that mean, and how many of the five tips are then within 1 cm of the
surface; and for comparison the human's fingertip distances at that frame.
"""
import sys

import warp as wp

wp.config.quiet = True
import numpy as np

from dexplore.assets import load_hand
from dexplore.data import load_corpus
from dexplore.env import DexploreEnv, EnvConfig
from dexplore.sim.config import SimConfig

hand_name = sys.argv[sys.argv.index("--hand") + 1] if "--hand" in sys.argv else "inspire"
sub = load_corpus().split("train")
n = len(sub.references)
env = DexploreEnv(load_hand(hand_name), sub, EnvConfig(hand=hand_name, world_count=n, device="cpu"),
                  SimConfig(world_count=n, randomize=False), world_sequences=np.arange(n))
w, bank = env.world, env.bank
frames = np.array([r.meta["phases"]["lift"][0] for r in sub.references])
seqs = np.arange(n)
lo, hi = np.asarray(w.layout.finger_lower), np.asarray(w.layout.finger_upper)
q0 = np.clip(0.0, lo, hi)
tips = env.fingertip_cols
best = np.full(n, np.inf)
best_c, best_near = np.zeros(n), np.zeros(n, int)
for c in np.linspace(0.0, 1.0, 21):
    fq = np.repeat((q0 + c * (hi - q0))[None], n, 0).astype(np.float32)
    w.reset(np.ones(n, np.int32), bank.root_pose[seqs, frames], fq, bank.obj_pose[seqs, frames])
    env._sense()
    d = env.surf_dist.numpy()[:, tips]
    mean = np.maximum(d, 0).mean(1)
    better = mean < best
    best[better], best_c[better] = mean[better], c
    best_near[better] = (np.abs(d) < 0.01).sum(1)[better]
human = np.maximum(bank.surf_dist[seqs, frames][:, env.fingertip_mano], 0)
for i, r in enumerate(sub.references):
    print(f"{r.name:<16} frame {frames[i]:3d}: robot at the reference palm, best closure {best_c[i]:.2f}: mean tip "
          f"distance {100 * best[i]:4.1f} cm, {best_near[i]} of 5 tips within 1 cm; human tips {100 * human[i].mean():4.1f} cm")
print(f"median over the train split: robot {100 * np.median(best):.1f} cm, human {100 * np.median(human.mean(1)):.1f} cm")
