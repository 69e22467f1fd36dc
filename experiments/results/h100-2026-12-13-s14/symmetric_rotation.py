"""Post-hoc: how many failures are spin about an object's symmetry axis (meaningless)?

    python symmetric_rotation.py RUN [SPLIT [MAX_ROTATION_ERR]]

Replays the run's policy (CPU, as dexplore-eval plays it) and judges every rollout twice: with
the full rotation error, and with the error of the object's symmetry axis only (none for a
sphere)."""
import dataclasses, sys
from pathlib import Path
import numpy as np
import warp as wp
wp.config.quiet = True
from dexplore.assets import load_hand
from dexplore.learn.policy_file import load_policy
from dexplore.learn.run_folder import resolve_run
from dexplore.data.corpus import load_run_corpus
from dexplore.eval.metrics import FrameErrors, SuccessCriteria, frame_errors, quat_angle, sequence_result
from dexplore.eval.rollout import evaluate
from dexplore.data.rotations import quat_rotate

AX = {"bottle": "z", "cylinder": "z", "torus": "z", "plate": "z", "cup": "z", "wine_glass": "z", "apple": "z",
      "flashlight": "x", "sphere": "all"}
run = Path(sys.argv[1])
_, ckpt, cfg = resolve_run(run, "sym")
policy, _ = load_policy(ckpt, "cpu")
sub = load_run_corpus(cfg.corpus, cfg.references).split(sys.argv[2] if len(sys.argv) > 2 else "train")
hand = load_hand(cfg.env.hand)
res = evaluate(policy, hand, sub, dataclasses.replace(cfg.env, device="cpu"), cfg.sim, record=True)
crit = SuccessCriteria(max_rotation_err=float(sys.argv[3]) if len(sys.argv) > 3 else 1.2)
ok_full = ok_sym = 0
for ref, row, ro in zip(sub.references, res["sequences"], res["rollouts"]):
    opos, oq = ro["object_pose"][:, :3], ro["object_pose"][:, 3:]
    rpos, refq = ro["ref_object_pose"][:, :3], ro["ref_object_pose"][:, 3:]
    kind = AX.get(ref.object_id, None)
    full = quat_angle(oq, refq)
    if kind == "all":
        rot = np.zeros_like(full)
    elif kind in ("x", "z"):
        a = np.array([1.0, 0, 0]) if kind == "x" else np.array([0, 0, 1.0])
        u = quat_rotate(oq.astype(np.float64), np.broadcast_to(a, (len(oq), 3)))
        v = quat_rotate(refq.astype(np.float64), np.broadcast_to(a, (len(oq), 3)))
        rot = np.arccos(np.clip(np.sum(u * v, -1), -1, 1))
    else:
        rot = full
    e = frame_errors(opos, oq, rpos, refq, ro["fingertips"], ro["ref_fingertips"])
    n = len(opos)
    r_full = sequence_result(ref.name, e, n, crit)
    r_sym = sequence_result(ref.name, FrameErrors(rot, e.translation, e.finger), n, crit)
    ok_full += r_full.success; ok_sym += r_sym.success
    if len(sys.argv) <= 3 and r_full.success != row["success"]:
        print("MISMATCH", ref.name, r_full.success, row["success"])
    print(f"{ref.name:<16} {ref.object_id:<11} sym={kind!s:<5} full: {r_full.success!s:<5} {r_full.ended_by:<30} "
          f"sym: {r_sym.success!s:<5} {r_sym.ended_by:<30} played {r_full.frames_played}/{r_sym.frames_played}")
m = len(sub.references)
print(f"success full {100*ok_full/m:.1f} %  symmetric {100*ok_sym/m:.1f} %")
