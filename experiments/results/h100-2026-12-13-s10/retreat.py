"""What the object does in the failed rollouts that end after the place phase began (place,
release, retreat), from a trace written by ../h100-2026-12-13-s9/trace_grasp.py:

    python retreat.py RUN TRACE.npz

For each such rollout, every 2nd frame from 6 frames before the release to its end: the
object's height and horizontal offset from the reference object, its tilt against the
reference (angle between the two objects' z axes), how many hand bodies touch it, the wrist's
distance from the reference wrist, and the object's distance from the wrist against the
reference's (positive: the object stays nearer the wrist than the reference's does, i.e. it
comes along)."""
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation as Rot

from dexplore.assets import load_hand
from dexplore.learn.run_folder import resolve_run
from dexplore.data.corpus import load_run_corpus
from dexplore.data.rotations import quat_rotate
from dexplore.env.reference_bank import mano_wrist_frame

run, trace = Path(sys.argv[1]), np.load(sys.argv[2])
_, _, cfg = resolve_run(run, "retreat")
refs = load_run_corpus(cfg.corpus, cfg.references).split("train").references
align = np.asarray(load_hand(cfg.env.hand).mano_wrist_to_root, np.float64)


def root_pos(ref):
    """(frames, 3) the reference robot-wrist positions, as dexplore.env.reference_bank builds them."""
    wpos, wquat = mano_wrist_frame(ref.keypoints.astype(np.float32))
    return wpos + quat_rotate(wquat, np.broadcast_to(align[:3], wpos.shape))


F, O, W, C = trace["F"], trace["O"], trace["W"], trace["C"]
csv = {l.split(",")[0]: l.strip().split(",") for l in open(Path(sys.argv[2]).with_suffix(".csv")) if not l.startswith("name")}
counts = {}
for i, ref in enumerate(refs):
    name, success, played, ended = csv[ref.name]
    ph = ref.meta["phases"]
    rwrist = root_pos(ref)
    played = int(played)
    if success == "True" or played < ph["place"][0]:
        continue
    phase = next(p for p, (a, b) in ph.items() if a <= played < b) if played < ph["retreat"][1] else "retreat"
    print(f"== {ref.name} ({ref.object_id}) ended_by {ended} at frame {played} ({phase}); phases "
          + " ".join(f"{p} {a}-{b}" for p, (a, b) in ph.items() if p in ("place", "release", "retreat")))
    steps = np.flatnonzero((F[:, i] >= ph["release"][0] - 6) & (F[:, i] <= played))
    seen = set()
    tilts, along = [], []
    for t in steps:
        f = int(F[t, i])
        if f in seen:
            continue
        seen.add(f)
        ro, rq = ref.object_pos[f], ref.object_quat[f]
        o, q = O[t, i, :3], O[t, i, 3:]
        tilt = np.degrees(np.arccos(np.clip((Rot.from_quat(q).as_matrix()[:, 2] @ Rot.from_quat(rq).as_matrix()[:, 2]), -1, 1)))
        d_sim = np.linalg.norm(o - W[t, i, :3])
        d_ref = np.linalg.norm(ro - rwrist[f])
        tilts.append(tilt)
        along.append(d_ref - d_sim)
        if f % 2 == 0 or f == played:
            print(f"  f{f:3d} dz {100*(o[2]-ro[2]):5.1f} dxy {100*np.linalg.norm(o[:2]-ro[:2]):5.1f} cm  tilt {tilt:5.1f} deg"
                  f"  contacts {C[t, i]:2d}  wrist err {100*np.linalg.norm(W[t, i, :3]-rwrist[f]):4.1f} cm"
                  f"  comes along {100*(d_ref-d_sim):5.1f} cm")
    if not along:
        continue
    kind = "carried" if along[-1] > 0.05 else ("tipped" if tilts[-1] > 30 else "other")
    counts[kind] = counts.get(kind, []) + [ref.name]
print("\nby what the object does at the rollout's end (carried: > 5 cm nearer the wrist than the "
      "reference's; tipped: tilted > 30 deg):")
for k, v in counts.items():
    print(f"  {k}: {len(v)}  {' '.join(v)}")

# every rollout that reached the release: how the object is set down at the release's first frame
print("\nat the first release frame (object height above the reference's, tilt against it), by outcome:")
rows = {"success": [], "failed": []}
for i, ref in enumerate(refs):
    name, success, played, ended = csv[ref.name]
    f = ref.meta["phases"]["release"][0]
    if int(played) <= f:
        continue
    t = int(np.flatnonzero(F[:, i] == f)[0])
    q, rq = O[t, i, 3:], ref.object_quat[f]
    tilt = np.degrees(np.arccos(np.clip(Rot.from_quat(q).as_matrix()[:, 2] @ Rot.from_quat(rq).as_matrix()[:, 2], -1, 1)))
    rows["success" if success == "True" else "failed"].append((100 * (O[t, i, 2] - ref.object_pos[f][2]), tilt, C[t, i]))
for k, v in rows.items():
    if v:
        a = np.array(v)
        print(f"  {k}: {len(v)} rollouts; height above the reference: median {np.median(a[:, 0]):.1f} cm "
              f"(max {a[:, 0].max():.1f}); tilt median {np.median(a[:, 1]):.1f} deg (max {a[:, 1].max():.1f}); "
              f"hand bodies touching: median {np.median(a[:, 2]):.0f}")
