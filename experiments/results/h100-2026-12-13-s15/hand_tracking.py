"""How closely each policy's fingertips follow the human's, phase by phase, on the train split.

    python hand_tracking.py RUN [RUN ...]

For every train sequence, one deterministic rollout per policy (as `dexplore-eval` plays it,
`evaluate(record=True)`), over all its frames (also past a first violation, so that every
rollout has release and retreat frames). Per phase of the reference (lift, move, release,
retreat), two means over the frames of the phase:
- E: the fingertip error [cm] (robot fingertip to the human's, mean over the five), as
  evaluation's E_finger;
- open: how much farther the robot's fingertips are from the object's centre than the human's
  are from the reference object's centre [cm]; negative: the hand is closed tighter on the object
  than the human's, positive: opened wider.
Sessions 10-15 found RSE behind w/o RSE on the toothpaste tubes and bottles (they fail in the
retreat) and ahead on the plates (w/o RSE fails them in the lift); this shows whether the
policies differ in how they follow the human's hand there.
"""
import dataclasses, sys
from pathlib import Path
import numpy as np
import warp as wp
wp.config.quiet = True
from dexplore.assets import load_hand
from dexplore.learn.policy_file import load_policy
from dexplore.learn.run_folder import resolve_run
from dexplore.data.corpus import load_run_corpus
from dexplore.eval.rollout import evaluate
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # experiments/
from eval_phases import OBJECT_GROUPS as groups

PH = ("lift", "move", "release", "retreat")
table = {}
for arg in sys.argv[1:]:
    run = Path(arg)
    _, ckpt, cfg = resolve_run(run, "hand_tracking")
    policy, _ = load_policy(ckpt, "cpu")
    sub = load_run_corpus(cfg.corpus, cfg.references).split("train")
    res = evaluate(policy, load_hand(cfg.env.hand), sub, dataclasses.replace(cfg.env, device="cpu"), cfg.sim,
                   record=True)
    per = {}
    for ref, row, ro in zip(sub.references, res["sequences"], res["rollouts"]):
        frames = np.asarray(ro["frames"])[: len(ro["fingertips"])]
        tips, rtips = ro["fingertips"], ro["ref_fingertips"][: len(ro["fingertips"])]
        oc, roc = ro["object_pose"][:, None, :3], ro["ref_object_pose"][: len(tips), None, :3]
        e = 100 * np.linalg.norm(tips - rtips, axis=-1).mean(-1)
        op = 100 * (np.linalg.norm(tips - oc, axis=-1) - np.linalg.norm(rtips - roc, axis=-1)).mean(-1)
        d = {"success": row["success"], "ended_by": row["ended_by"], "played": row["frames_played"]}
        for p in PH:
            a, b = ref.meta["phases"][p]
            m = (frames >= a) & (frames <= b)
            d[p] = (float(e[m].mean()), float(op[m].mean())) if m.any() else (np.nan, np.nan)
        per[ref.name] = d
    table[run.name] = per
    print(f"== {run.name} (RSE {'on' if cfg.env.rse else 'off'}, seed {cfg.env.seed}): "
          f"train success {res['overall']['success_rate']:.1f} %")
    print(f"{'sequence':<16} {'outcome':<16}" + "".join(f"{p + ' E / open':>22}" for p in PH))
    for name, d in per.items():
        out = "OK" if d["success"] else f"{d['ended_by'][:10]} @{d['played']}"
        print(f"{name:<16} {out:<16}" + "".join(f"{d[p][0]:>12.1f} / {d[p][1]:>5.1f}" for p in PH))
    for label, keep in (("successes", True), ("failures", False)):
        rows = [d for d in per.values() if d["success"] == keep]
        if rows:
            print(f"mean over {len(rows)} {label:<10}" + " " * 6 + "".join(
                f"{np.nanmean([r[p][0] for r in rows]):>12.1f} / {np.nanmean([r[p][1] for r in rows]):>5.1f}" for p in PH))
print("\n== by object group: mean E / open [cm] per phase (successes of the group / its sequences)")
for g, names in groups.items():
    print(g)
    for run, per in table.items():
        rows = [per[n] for n in names]
        print(f"  {run:<14} {sum(r['success'] for r in rows)}/{len(rows)}" + "".join(
            f"  {p} {np.nanmean([r[p][0] for r in rows]):5.1f} / {np.nanmean([r[p][1] for r in rows]):5.1f}" for p in PH))
