"""Which hand bodies touch the object from the release (or another phase) on, with the finger joint angles and
the fingertips' place in the object frame (radius from its z axis, height above its base),
for named train sequences. CPU replay, as dexplore-eval plays it:

    python retreat_contacts.py RUN cup_000,cup_002 [PHASE]   (from PHASE on; default: release)
"""
import dataclasses
import sys
from pathlib import Path

import numpy as np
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

names = sys.argv[2].split(",")
START = sys.argv[3] if len(sys.argv) > 3 else "release"
_, ckpt, cfg = resolve_run(Path(sys.argv[1]), "retreat_contacts")
policy, _ = load_policy(ckpt, "cpu")
train = load_run_corpus(cfg.corpus, cfg.references).split("train")
sub = Corpus(tuple(train.get(n) for n in names), tuple("train" for _ in names))


class Spy:
    """The policy, logging the world's read-outs before each step."""

    def __init__(self, p):
        self.p, self.log = p, []

    def bind(self, env):
        self.env, self.v = env, env.world.torch_views()

    def __call__(self, obs):
        v = self.v
        self.log.append(tuple(x.cpu().numpy().copy() for x in (
            self.env.frame_tensor(), v["contacts"], v["object_pose"], v["joint_q"], v["keypoints"])))
        return self.p(obs)


spy = Spy(policy)
res = evaluate(spy, load_hand(cfg.env.hand), sub, dataclasses.replace(cfg.env, device="cpu"), cfg.sim)
bodies = spy.env.world.contact_body_names
tips = spy.env.fingertip_cols
for i, ref in enumerate(sub.references):
    ph, row = ref.meta["phases"], res["sequences"][i]
    base = load_object(ref.object_id).rest_height
    print(f"== {ref.name}: {'success' if row['success'] else row['ended_by'] + ' at frame ' + str(row['frames_played'])}; "
          f"release {ph['release']} retreat {ph['retreat']}")
    for frame, contact, obj, q, kp in spy.log:
        f = int(frame[i])
        if f < ph[START][0] - 2 or f > row["frames_played"] or f % 2:
            continue
        rel = quat_rotate(np.repeat(quat_conj(obj[i, 3:].astype(np.float64))[None], len(tips), 0),
                          kp[i, tips].astype(np.float64) - obj[i, :3])
        where = " ".join(f"({100 * np.hypot(*p[:2]):.1f},{100 * (p[2] + base):.1f})" for p in rel)
        touching = ",".join(bodies[b] for b in np.nonzero(contact[i] > 0.5)[0]) or "-"
        print(f"  frame {f:3d}  object z {100 * obj[i, 2]:5.1f} cm  finger q {np.round(q[i, 6:], 2)}  "
              f"tips (r, h) cm {where}  touching {touching}")
