"""Does the open Inspire hand clear the object along the reference's own retreat?

    python retreat_clearance.py [--hand inspire]

For every train sequence and every frame from its release phase to its end: the robot hand
placed at the reference palm pose (the env's palm alignment, no learning), every finger joint at
its lower limit (the fully open hand that `release_override.py` forces, finger actions -1), the
object at its reference pose; one control step of physics with the hand's PD holding that pose,
then the world's contact read-out (hand bodies within `SimConfig.contact_dist` of the object).
Prints, per sequence, on how many of those frames any hand body touches the object and which
bodies do, and the last frame on which one does. The human hand clears the object by
construction (its fingertips open to the grasp's open pose and the wrist backs off).
A control checks that the read-out sees contacts: at the first release frame, with every finger
joint at 90 % of its range (closed), it counts the sequences whose hand touches the object.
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
refs = sub.references
n = len(refs)
env = DexploreEnv(load_hand(hand_name), sub, EnvConfig(hand=hand_name, world_count=n, device="cpu"),
                  SimConfig(world_count=n, substeps=4, randomize=False), world_sequences=np.arange(n))
w, bank = env.world, env.bank
seqs = np.arange(n)
open_q = np.repeat(np.asarray(w.layout.finger_lower, np.float32)[None], n, 0)
release = np.array([r.meta["phases"]["release"][0] for r in refs])
ends = np.array([r.num_frames for r in refs])
names = w.contact_body_names
touch_frames = [[] for _ in range(n)]
bodies = [set() for _ in range(n)]
for k in range(int((ends - release).max())):
    f = np.minimum(release + k, ends - 1)
    live = release + k < ends
    w.reset(np.ones(n, np.int32), bank.root_pose[seqs, f], open_q, bank.obj_pose[seqs, f])
    w.step()
    c = w.contacts.numpy().astype(bool)
    for i in np.flatnonzero(live & c.any(1)):
        touch_frames[i].append(int(f[i]))
        bodies[i] |= {names[b] for b in np.flatnonzero(c[i])}
lo, hi = np.asarray(w.layout.finger_lower), np.asarray(w.layout.finger_upper)
closed_q = np.repeat((lo + 0.9 * (hi - lo)).astype(np.float32)[None], n, 0)
w.reset(np.ones(n, np.int32), bank.root_pose[seqs, release], closed_q, bank.obj_pose[seqs, release])
w.step()
closed_touch = w.contacts.numpy().astype(bool).sum(1)
blocked = 0
for i, r in enumerate(refs):
    ph = r.meta["phases"]
    total = ends[i] - release[i]
    t = touch_frames[i]
    retreat_touch = [x for x in t if x >= ph["retreat"][0]]
    blocked += bool(retreat_touch)
    print(f"{r.name:<16} release {ph['release'][0]:3d}, retreat {ph['retreat'][0]:3d}-{ph['retreat'][1]:3d}: open hand "
          f"touches on {len(t):2d}/{total} frames ({len(retreat_touch):2d} in the retreat"
          f"{', last ' + str(t[-1]) if t else ''}) {' '.join(sorted(bodies[i]))}")
print(f"sequences whose open hand still touches the object in the retreat, at the reference palm: {blocked}/{n}")
print(f"control, closed hand (90 % of each finger range) at the first release frame: {int((closed_touch > 0).sum())}/{n} "
      f"sequences touch, median {int(np.median(closed_touch))} hand bodies")
