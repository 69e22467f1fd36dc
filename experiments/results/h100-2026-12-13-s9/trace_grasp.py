"""Replay a run's policy on the train split on the CPU (as dexplore-eval plays it: one world
per sequence, from frame 0, randomization off, the policy's mean action) and print, for each
failed rollout, its last 25 frames: object rotation and position errors, the object's height
against the reference, the number of hand bodies touching it, the object's rotation in the
wrist frame since the lift began, and the wrist position error. The rollouts and their
success / ended_by are ``dexplore.eval.rollout.evaluate``'s own; a policy wrapper records the
wrist, contacts, joints and actions. Saves the raw trace (frames, object and wrist poses,
contacts, fingertips, policy actions, joint positions; after a sequence's end its last frame
is repeated) to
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
from scipy.spatial.transform import Rotation as Rot

from dexplore.assets import load_hand
from dexplore.learn.policy_file import load_policy
from dexplore.learn.run_folder import resolve_run
from dexplore.data.corpus import load_run_corpus
from dexplore.eval.metrics import frame_errors
from dexplore.eval.rollout import evaluate


class Recorder:
    """The wrapped policy; each call also records the state it acts on (the wrist pose, the
    number of hand bodies touching the object, the joint positions) and the action it returns.
    ``evaluate`` binds it to its env, so the rollouts and their judgement are evaluate's own."""

    def __init__(self, policy):
        self.policy, self.W, self.C, self.Q, self.A = policy, [], [], [], []

    def bind(self, env) -> None:
        self.env, self.views = env, env.world.torch_views()

    def record_state(self) -> None:
        v = self.views
        self.W.append(v["wrist_pose"].cpu().numpy().copy())
        self.C.append(v["contacts"].cpu().numpy().sum(1))
        self.Q.append(v["joint_q"].cpu().numpy().copy())

    def __call__(self, obs):
        self.record_state()
        a = self.policy(obs)
        self.A.append(a.cpu().numpy().copy())
        return a


run = Path(sys.argv[1])
out = Path(sys.argv[sys.argv.index("--out") + 1]) if "--out" in sys.argv else Path(".")
_, ckpt, cfg = resolve_run(run, "trace_grasp")
policy, _ = load_policy(ckpt, "cpu")
sub = load_run_corpus(cfg.corpus, cfg.references).split("train")
rec = Recorder(policy)
res = evaluate(rec, load_hand(cfg.env.hand), sub, dataclasses.replace(cfg.env, device="cpu"), cfg.sim, record=True)
rec.record_state()  # the state after the last step
env, bank = rec.env, rec.env.bank
# states after each step (the one a call acts on is the one the step before left)
W, C, Q = (np.stack(x[1:]) for x in (rec.W, rec.C, rec.Q))
A = np.stack(rec.A)
# evaluate records each rollout up to its sequence's end; hold its last row after that
steps = len(A)
pad = lambda x: np.concatenate([x, np.repeat(x[-1:], steps - len(x), 0)])
F, O, T = (np.stack([pad(r[k]) for r in res["rollouts"]], 1) for k in ("frames", "object_pose", "fingertips"))
np.savez(out / f"{run.name}_trace.npz", F=F, O=O, W=W, C=C, T=T, A=A, Q=Q)
with open(out / f"{run.name}_trace.csv", "w") as table:
    table.write("name,success,frames_played,ended_by\n")
    for i, (ref, row) in enumerate(zip(sub.references, res["sequences"])):
        table.write(f"{ref.name},{row['success']},{row['frames_played']},{row['ended_by']}\n")
        played, bad, ph = int(bank.lengths[i]) - 1, row["frames_played"], ref.meta["phases"]
        print(f"== {ref.name} success {row['success']} ended_by {row['ended_by']} played {bad}/{played} phases {ph}")
        if row["success"]:
            continue
        f = F[:played, i]
        ro = bank.obj_pose[i, f]
        e = frame_errors(O[:played, i, :3], O[:played, i, 3:], ro[:, :3], ro[:, 3:], T[:played, i],
                         bank.keypoints[i][f][:, env.fingertip_mano])
        # the object's rotation in the wrist frame, from the frame before the lift starts
        t0 = max(0, (ph["lift"][0] if "lift" in ph else 0) - 1)
        rel = Rot.from_quat(W[:played, i, 3:]).inv() * Rot.from_quat(O[:played, i, 3:])
        for t in range(max(0, bad - 25), min(played, bad + 2)):
            relang = (rel[t0].inv() * rel[t]).magnitude()
            print(f"  f{f[t]:3d} rot {e.rotation[t]:.2f} pos {100*e.translation[t]:5.1f}cm dz {100*(O[t,i,2]-ro[t,2]):5.1f} "
                  f"contacts {C[t,i]} obj-in-wrist rot since lift {relang:.2f} wristerr "
                  f"{100*np.linalg.norm(W[t,i,:3]-bank.root_pose[i,f[t],:3]):.1f}")
