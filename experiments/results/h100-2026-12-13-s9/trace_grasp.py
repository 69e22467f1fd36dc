"""Replay a run's policy on the train split on the CPU (as dexplore-eval plays it: one world
per sequence, from frame 0, randomization off, the policy's mean action) and print, for each
failed rollout, its last 25 frames: object rotation and position errors, the object's height
against the reference, the number of hand bodies touching it, the object's rotation in the
wrist frame since the lift began, and the wrist position error. Saves the raw trace (frames,
object and wrist poses, contacts, fingertips, policy actions, joint positions) to
RUN_NAME_trace.npz in --out, and each rollout's success, frames played and ended_by to
RUN_NAME_trace.csv beside it.

    python trace_grasp.py RUN [--out DIR]
"""
import dataclasses
import sys
from pathlib import Path

import warp as wp

wp.config.quiet = True
import numpy as np
import torch
from scipy.spatial.transform import Rotation as Rot

from dexplore.assets import load_hand
from dexplore.cli.evaluate import load_policy, resolve_run
from dexplore.cli.train import _load_corpus
from dexplore.env import DexploreEnv
from dexplore.eval.metrics import SuccessCriteria, frame_errors, sequence_result

run = Path(sys.argv[1])
out = Path(sys.argv[sys.argv.index("--out") + 1]) if "--out" in sys.argv else Path(".")
_, ckpt, cfg = resolve_run(run, "trace_grasp")
policy, _ = load_policy(ckpt, "cpu")
corpus = _load_corpus(cfg)
sub = corpus.split("train")
refs = list(sub.references); n = len(refs)
hand = load_hand(cfg.env.hand)
env_cfg = dataclasses.replace(cfg.env, device="cpu", world_count=n)
sim_cfg = dataclasses.replace(cfg.sim, randomize=False)
env = DexploreEnv(hand, sub, env_cfg, sim_cfg, world_sequences=np.arange(n))
obs = env.reset_for_evaluation(np.arange(n))
views = env.world.torch_views()
steps = int(env.bank.lengths.max()) - 1
F = np.zeros((steps, n), int); O = np.zeros((steps, n, 7)); W = np.zeros((steps, n, 7)); C = np.zeros((steps, n), int); A = np.zeros((steps, n, env.num_actions)); Q = np.zeros((steps, n, views["joint_q"].shape[1]))
T = np.zeros((steps, n, len(env.fingertip_cols), 3))
with torch.no_grad():
    for t in range(steps):
        act = policy(obs); A[t] = act.cpu().numpy(); obs, *_ = env.step(act); Q[t] = views["joint_q"].cpu().numpy()
        F[t] = env.frame_tensor().cpu().numpy(); O[t] = views["object_pose"].cpu().numpy()
        W[t] = views["wrist_pose"].cpu().numpy(); C[t] = views["contacts"].cpu().numpy().sum(1)
        T[t] = views["keypoints"][:, env.fingertip_cols].cpu().numpy()
np.savez(out / f"{run.name}_trace.npz", F=F, O=O, W=W, C=C, T=T, A=A, Q=Q)
crit = SuccessCriteria()
table = open(out / f"{run.name}_trace.csv", "w")
table.write("name,success,frames_played,ended_by\n")
for i, ref in enumerate(refs):
    played = int(env.bank.lengths[i]) - 1
    f = F[:played, i]; ro = env.bank.obj_pose[i, f]
    e = frame_errors(O[:played, i, :3], O[:played, i, 3:], ro[:, :3], ro[:, 3:], T[:played, i], env.bank.keypoints[i][f][:, env.fingertip_mano])
    r = sequence_result(ref.name, e, played, crit)
    ph = ref.meta["phases"]
    bad = r.frames_played
    table.write(f"{ref.name},{r.success},{r.frames_played},{r.ended_by}\n")
    print(f"== {ref.name} success {r.success} ended_by {r.ended_by} played {r.frames_played}/{played} phases {ph}")
    if r.success: continue
    # relative rotation object vs wrist, measured from the lift start
    a = ph["lift"][0] if "lift" in ph else 0
    def rel(t, i=i):
        return Rot.from_quat(W[t, i, 3:]).inv() * Rot.from_quat(O[t, i, 3:])
    t0 = max(0, a - 1)
    for t in range(max(0, bad - 25), min(played, bad + 2)):
        relang = (rel(t0).inv() * rel(t)).magnitude()
        print(f"  f{f[t]:3d} rot {e.rotation[t]:.2f} pos {100*e.translation[t]:5.1f}cm dz {100*(O[t,i,2]-ro[t,2]):5.1f} "
              f"contacts {C[t,i]} obj-in-wrist rot since lift {relang:.2f} wristerr {100*np.linalg.norm(W[t,i,:3]-env.bank.root_pose[i,f[t],:3]):.1f}")
table.close()
