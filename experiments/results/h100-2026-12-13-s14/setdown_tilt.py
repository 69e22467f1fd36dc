"""Object tilt (its axis against the reference's) at the set-down: the first frame of the
reference's release phase, per train sequence, with the rollout's outcome."""
import dataclasses, sys
from pathlib import Path
import numpy as np
import warp as wp
wp.config.quiet = True
from dexplore.assets import load_hand
from dexplore.learn.policy_file import load_policy
from dexplore.learn.run_folder import resolve_run
from dexplore.data.corpus import load_run_corpus
from dexplore.data.rotations import quat_rotate
from dexplore.eval.rollout import evaluate
run = Path(sys.argv[1])
_, ckpt, cfg = resolve_run(run, "tilt")
policy, _ = load_policy(ckpt, "cpu")
sub = load_run_corpus(cfg.corpus, cfg.references).split("train")
res = evaluate(policy, load_hand(cfg.env.hand), sub, dataclasses.replace(cfg.env, device="cpu"), cfg.sim,
               record=True)
z = np.array([0, 0, 1.0])
rows = []
for ref, row, ro in zip(sub.references, res["sequences"], res["rollouts"]):
    opos, oq = ro["object_pose"][:, :3], ro["object_pose"][:, 3:]
    rpos, rq = ro["ref_object_pose"][:, :3], ro["ref_object_pose"][:, 3:]
    f_rel = ref.meta["phases"]["release"][0]
    played = row["frames_played"]
    # the rollout's frame index t plays reference frame t+1 (the first step starts at frame 0)
    t = min(f_rel - 1, len(oq) - 1)
    u = quat_rotate(oq[t].astype(np.float64), z); v = quat_rotate(rq[t].astype(np.float64), z)
    tilt = np.degrees(np.arccos(np.clip(u @ v, -1, 1)))
    dz = 100 * (opos[t, 2] - rpos[t, 2])
    reached = played > f_rel - 1 or row["success"]
    rows.append((ref.name, row["success"], row["ended_by"], played, f_rel, reached, tilt, dz))
    print(f"{ref.name:<16} {'OK' if row['success'] else row['ended_by'][:15]:<16} played {played:>3} release {f_rel:>3} "
          f"{'reached' if reached else '-------'}  tilt at set-down {tilt:5.1f} deg  dz {dz:5.1f} cm")
ok = [r[6] for r in rows if r[1]]; bad = [r[6] for r in rows if r[5] and not r[1]]
print(f"successes: {len(ok)}, median tilt {np.median(ok):.1f} deg (max {max(ok):.1f}); reached the set-down but failed: "
      f"{len(bad)}, median tilt {np.median(bad) if bad else float('nan'):.1f} deg")
