"""What a start from the state cache costs a trained policy, with and without the applied action.

    python restart_ab.py RUN [--at 60 95]

Plays every train sequence from frame 0 as `dexplore-eval` does (CPU, randomization off, the
policy's mean action), in 1 + 2 x len(--at) copies in one batch:
- "as is": never interrupted;
- at each step t of --at, two copies are restarted from their own state, as a start from the
  cache does: `HandObjectWorld.reset` with the wrist pose, finger positions and velocities, object
  pose and velocity the world has then (the wrist's velocity is not in the cache, so it starts at
  rest in both). One copy then gets the previous action of a cached start before commit 2b03c94,
  the action that holds the pose ("hold": finger targets at the current positions); the other
  the action the rollout had applied ("applied", what the cache now keeps).
Every copy is judged on the whole sequence with evaluation's criteria. Prints the success rate
of each arm and the sequences whose outcome differs from "as is"; and, 1, 3 and 6 steps after
each restart, how far the restarted copies' objects are from the uninterrupted copy's and how
far they have moved in the wrist frame since the restart (median over the sequences whose
object is then lifted off the table by more than 2 cm in the uninterrupted copy).
"""
import dataclasses
import sys
from pathlib import Path

import warp as wp

wp.config.quiet = True
import numpy as np
import torch

from dexplore.assets import load_hand
from dexplore.learn.policy_file import load_policy
from dexplore.learn.run_folder import resolve_run
from dexplore.data.corpus import load_run_corpus
from dexplore.env import DexploreEnv
from dexplore.eval.metrics import SuccessCriteria, frame_errors, sequence_result

run = Path(sys.argv[1])
at = [int(x) for x in sys.argv[sys.argv.index("--at") + 1:]] if "--at" in sys.argv else [60, 95]
_, ckpt, cfg = resolve_run(run, "restart_ab")
policy, _ = load_policy(ckpt, "cpu")
sub = load_run_corpus(cfg.corpus, cfg.references).split("train")
refs = sub.references
n = len(refs)
arms = ["as is"] + [f"{kind} at step {t}" for t in at for kind in ("hold", "applied")]
copies = len(arms)
seqs = np.tile(np.arange(n), copies)
N = n * copies
env = DexploreEnv(load_hand(cfg.env.hand), sub, dataclasses.replace(cfg.env, device="cpu", world_count=N),
                  dataclasses.replace(cfg.sim, randomize=False), world_sequences=seqs)
obs = env.reset_for_evaluation(seqs)
w, bank = env.world, env.bank
v = w.torch_views()
steps = int(bank.lengths.max()) - 1
frames = np.zeros((steps, N), np.int64)
obj = np.zeros((steps, N, 7), np.float32)
tips = np.zeros((steps, N, len(env.fingertip_cols), 3), np.float32)
wrist = np.zeros((steps, N, 7), np.float32)
with torch.no_grad():
    for t in range(steps):
        if t in at:
            k = at.index(t)
            hold_rows = np.arange(n) + n * (1 + 2 * k)
            applied_rows = hold_rows + n
            mask = np.zeros(N, np.int32)
            mask[hold_rows] = mask[applied_rows] = 1
            applied = env.prev_action.numpy().copy()  # the action the last step applied
            state = [v[name].numpy().copy() for name in ("wrist_pose", "joint_q", "joint_qd", "object_pose", "object_vel")]
            w.reset(mask, state[0], state[1], state[3], finger_qd=state[2], object_vel=state[4])
            prev = env.prev_action.numpy().copy()
            prev[hold_rows] = v["actions"].numpy()[hold_rows]  # reset wrote the hold action there
            prev[applied_rows] = applied[applied_rows]
            env.prev_action.assign(prev)
            env.prev_qd.assign(v["joint_qd"].numpy())
            env._observe()
            obs = env._t_obs
        obs, _, _, _ = env.step(policy(obs))
        frames[t] = env.frame_tensor().cpu().numpy()
        obj[t] = v["object_pose"].numpy()
        tips[t] = v["keypoints"].numpy()[:, env.fingertip_cols]
        wrist[t] = v["wrist_pose"].numpy()
crit = SuccessCriteria()
ok = np.zeros((copies, n), bool)
ended = [[""] * n for _ in range(copies)]
for c in range(copies):
    for i, ref in enumerate(refs):
        col = c * n + i
        played = int(bank.lengths[i]) - 1
        f = frames[:played, col]
        ro = bank.obj_pose[i, f]
        e = frame_errors(obj[:played, col, :3], obj[:played, col, 3:], ro[:, :3], ro[:, 3:], tips[:played, col],
                         bank.keypoints[i][f][:, env.fingertip_mano])
        r = sequence_result(ref.name, e, played, crit)
        ok[c, i], ended[c][i] = r.success, f"{r.frames_played}"
for c, arm in enumerate(arms):
    changed = [f"{refs[i].name} ({'now ok' if ok[c, i] else 'now fails'})" for i in range(n) if ok[c, i] != ok[0, i]]
    print(f"{arm:<22} success {100 * ok[c].mean():5.1f} % ({ok[c].sum()}/{n}); differs from 'as is' on "
          f"{len(changed)}: {', '.join(changed)}")


def in_wrist(t, col):
    """The object's position in the wrist frame after step t."""
    from scipy.spatial.transform import Rotation as Rot
    return Rot.from_quat(wrist[t, col, 3:]).inv().apply(obj[t, col, :3] - wrist[t, col, :3])


print("\nafter each restart (sequences whose object is lifted > 2 cm in the uninterrupted copy):")
for k, t in enumerate(at):
    held = [i for i in range(n) if obj[t - 1, i, 2] - bank.obj_pose[i, 0, 2] > 0.02]
    for j, kind in enumerate(("hold", "applied")):
        c = 1 + 2 * k + j
        parts = []
        for d in (1, 3, 6):
            gap = [np.linalg.norm(obj[t + d - 1, c * n + i, :3] - obj[t + d - 1, i, :3]) for i in held]
            slip = [np.linalg.norm(in_wrist(t + d - 1, c * n + i) - in_wrist(t - 1, c * n + i)) for i in held]
            parts.append(f"+{d}: {100 * np.median(gap):.2f} / {100 * np.median(slip):.2f} cm")
        print(f"  {kind:<8} at step {t} ({len(held)} held): object from the uninterrupted one / moved in the wrist frame  "
              + "; ".join(parts))
