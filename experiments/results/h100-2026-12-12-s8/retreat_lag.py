"""Replay a policy on chosen sequences on the CPU (as dexplore-eval does, domain randomization
off) and print, from two frames before each retreat, the reference wrist speed, the offset
between the robot's and the reference's fingertip centroids, and the mean fingertip error
(evaluation's fingertip limit is 12 cm).

    python retreat_lag.py RUN SEQ[,SEQ...] [wrist_pos_scale=X]

RUN is a run folder (e.g. a `run.tgz` of experiments/gpu/training.sh, unpacked);
wrist_pos_scale=X replays with another action scale than the run trained with.
"""
import dataclasses
import sys
from pathlib import Path

import warp as wp

wp.config.quiet = True
wp.config.log_level = wp.LOG_WARNING

import numpy as np

from dexplore.assets import load_hand
from dexplore.learn.policy_file import load_policy
from dexplore.learn.run_folder import resolve_run
from dexplore.data.corpus import load_run_corpus
from dexplore.data.corpus import Corpus
from dexplore.eval.rollout import evaluate

run, names = Path(sys.argv[1]), sys.argv[2].split(",")
extra = dict(a.split("=") for a in sys.argv[3:])
_, ckpt, cfg = resolve_run(run, "retreat_lag")
if "wrist_pos_scale" in extra:
    cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, wrist_pos_scale=float(extra["wrist_pos_scale"])))
policy, _ = load_policy(ckpt, "cpu")
corpus = load_run_corpus(cfg.corpus, cfg.references)
sub = Corpus(tuple(corpus.get(n) for n in names))
hand = load_hand(cfg.env.hand)
res = evaluate(policy, hand, sub, dataclasses.replace(cfg.env, device="cpu"), cfg.sim, record=True)
mano = [k.mano_index for k in hand.fingertips]
for ref, seq, ro in zip(sub.references, res["sequences"], res["rollouts"]):
    a, b = ref.meta["phases"]["retreat"]
    f, tips = ro["frames"], ro["fingertips"]
    ref_tips = ref.keypoints[f][:, mano]
    centroid = np.linalg.norm(tips.mean(1) - ref_tips.mean(1), axis=-1)
    err = np.linalg.norm(tips - ref_tips, axis=-1).mean(-1)
    v = np.linalg.norm(np.diff(ref.wrist_pos, axis=0), axis=1) * ref.fps
    print(f"{ref.name}: success {seq['success']}, ended_by {seq['ended_by'] or '-'}, played {seq['frames_played']}"
          f" of {seq['frames_total']}, retreat frames {a}-{b}")
    for t in range(len(f)):
        if f[t] >= a - 2:
            print(f"  frame {f[t]:3d}  reference wrist speed {v[min(f[t], len(v) - 1)]:.2f} m/s  "
                  f"fingertip-centroid offset {100 * centroid[t]:5.1f} cm  mean fingertip error {100 * err[t]:5.1f} cm")
