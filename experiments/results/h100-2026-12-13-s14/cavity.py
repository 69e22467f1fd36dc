"""Where a policy's fingertips are on the hollow objects (cups, wine glasses): inside the
object's cavity (inside the mesh's convex hull, outside the solid) or outside it, against
where the reference's (MANO) fingertips are. CPU replay, as dexplore-eval plays it:

    python cavity.py RUN [SEQUENCE ...]   (default: the cup and wine glass train sequences)

Prints, every 4th frame from the reference's close phase to the rollout's end, how many of
the robot's 5 fingertips and of the reference's 5 are in the cavity, and the object's height
against the reference's."""
import dataclasses
import sys
from pathlib import Path

import numpy as np
import trimesh
import warp as wp

wp.config.quiet = True
from dexplore.assets import load_hand  # noqa: E402
from dexplore.assets.objects import load_object  # noqa: E402
from dexplore.learn.policy_file import load_policy  # noqa: E402
from dexplore.learn.run_folder import resolve_run  # noqa: E402
from dexplore.data.corpus import load_run_corpus  # noqa: E402
from dexplore.data.corpus import Corpus  # noqa: E402
from dexplore.data.rotations import quat_conj, quat_rotate  # noqa: E402
from dexplore.eval.rollout import evaluate  # noqa: E402

run = Path(sys.argv[1])
_, ckpt, cfg = resolve_run(run, "cavity")
policy, _ = load_policy(ckpt, "cpu")
train = load_run_corpus(cfg.corpus, cfg.references).split("train")
names = sys.argv[2:] or [r.name for r in train.references if r.object_id in ("cup", "wine_glass")]
sub = Corpus(tuple(train.get(n) for n in names), tuple("train" for _ in names))
res = evaluate(policy, load_hand(cfg.env.hand), sub, dataclasses.replace(cfg.env, device="cpu"), cfg.sim,
               record=True)


def in_cavity(obj_id: str, pts_obj: np.ndarray) -> np.ndarray:
    """(P, 3) points in the object frame -> (P,) bool: inside the convex hull, outside the solid."""
    mesh = load_object(obj_id).mesh
    return mesh.convex_hull.contains(pts_obj) & ~mesh.contains(pts_obj)


def to_object(pos, quat, pts):
    """World points (T, K, 3) -> the object frame of poses (T, 3) + (T, 4) xyzw."""
    t, k = pts.shape[:2]
    q = np.repeat(quat_conj(quat.astype(np.float64))[:, None], k, 1).reshape(-1, 4)
    return quat_rotate(q, (pts - pos[:, None]).reshape(-1, 3).astype(np.float64)).reshape(t, k, 3)


total = {"robot": 0, "reference": 0, "frames": 0}
for ref, row, ro in zip(sub.references, res["sequences"], res["rollouts"]):
    opos, oq = ro["object_pose"][:, :3], ro["object_pose"][:, 3:]
    rpos, rq = ro["ref_object_pose"][:, :3], ro["ref_object_pose"][:, 3:]
    tips, rtips = ro["fingertips"], ro["ref_fingertips"]
    ph = ref.meta["phases"]
    n = row["frames_played"]
    robot = to_object(opos, oq, tips)
    human = to_object(rpos, rq, rtips)
    inside_r = in_cavity(ref.object_id, robot.reshape(-1, 3)).reshape(robot.shape[:2])
    inside_h = in_cavity(ref.object_id, human.reshape(-1, 3)).reshape(human.shape[:2])
    ok = "success" if row["success"] else f"{row['ended_by']} at frame {n}"
    print(f"== {ref.name}: {ok}; close {ph['close']} lift {ph['lift']} place {ph['place']} release {ph['release']} "
          f"retreat {ph['retreat']}")
    for t in range(ph["close"][0], n, 4):
        print(f"  frame {t + 1:3d}: fingertips in the cavity: robot {inside_r[t].sum()} of 5, reference "
              f"{inside_h[t].sum()} of 5; object height {100 * (opos[t, 2] - rpos[t, 2]):+5.1f} cm against the reference's")
    span = slice(ph["lift"][0], min(n, ph["retreat"][1]))
    total["robot"] += int(inside_r[span].any(axis=1).sum())
    total["reference"] += int(inside_h[span].any(axis=1).sum())
    total["frames"] += len(inside_r[span])
print(f"frames from the lift on with a fingertip in the cavity: robot {total['robot']} / reference {total['reference']} "
      f"of {total['frames']}")
