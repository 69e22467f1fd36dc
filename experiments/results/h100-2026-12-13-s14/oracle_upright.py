"""What tracking the object's tilt would be worth: replay a run's policy on the train split
(CPU, as dexplore-eval plays it) as it is, and with an oracle added to its wrist rotation
action that turns the held object's axis toward the reference's (world x-y components of
the rotation from the simulated to the reference object: tilt only, no spin about world z)
over a window of the reference's phases.

    python oracle_upright.py RUN [GAIN]

Variants: as is; the oracle from the place phase to the end of the release; from the lift
to the end of the release. Prints each variant's train success and the sequences whose
outcome changed. A sequence that fails as is and succeeds with the oracle failed on the
object's tilt.
"""
import dataclasses
import sys
from pathlib import Path

import numpy as np
import torch
import warp as wp

wp.config.quiet = True
from dexplore.assets import load_hand  # noqa: E402
from dexplore.learn.policy_file import load_policy  # noqa: E402
from dexplore.learn.run_folder import resolve_run  # noqa: E402
from dexplore.data.corpus import load_run_corpus  # noqa: E402
from dexplore.data.rotations import quat_conj, quat_mul, quat_rotate, quat_to_axis_angle  # noqa: E402
from dexplore.eval.rollout import evaluate  # noqa: E402


class UprightOracle:
    """The policy, plus a wrist rotation residual (root frame) that turns the object's tilt
    toward the reference's by GAIN of the error per control step, on frames [lo, hi) of each
    world's sequence."""

    def __init__(self, policy, windows, gain, rot_scale):
        self.policy, self.win, self.gain, self.scale = policy, np.asarray(windows), gain, rot_scale

    def bind(self, env):
        self.env, self.v = env, env.world.torch_views()

    def __call__(self, obs):
        a = self.policy(obs).clone()
        seq = self.env.seq.numpy().astype(np.int64)
        frame = self.env.frame_tensor().cpu().numpy().astype(np.int64)
        lo, hi = self.win[seq, 0], self.win[seq, 1]
        on = (frame >= lo) & (frame < hi)
        if not on.any():
            return a
        obj = self.v["object_pose"].cpu().numpy().astype(np.float64)
        root = self.v["wrist_pose"].cpu().numpy().astype(np.float64)
        f = np.minimum(frame, self.env.bank.lengths[seq] - 1)
        q_ref = self.env.bank.obj_pose[seq, f, 3:].astype(np.float64)
        # world rotation taking the simulated object to the reference one; keep its tilt part
        w = quat_to_axis_angle(quat_mul(q_ref, quat_conj(obj[:, 3:])))
        w[:, 2] = 0.0
        r = quat_rotate(quat_conj(root[:, 3:]), w)  # into the root frame
        corr = np.clip(self.gain * r / self.scale, -1.0, 1.0)
        corr[~on] = 0.0
        a[:, 3:6] = torch.clamp(a[:, 3:6] + torch.as_tensor(corr, dtype=a.dtype), -1.0, 1.0)
        return a


run = Path(sys.argv[1])
gain = float(sys.argv[2]) if len(sys.argv) > 2 else 0.3
_, ckpt, cfg = resolve_run(run, "oracle_upright")
policy, _ = load_policy(ckpt, "cpu")
sub = load_run_corpus(cfg.corpus, cfg.references).split("train")
hand = load_hand(cfg.env.hand)
env_cfg = dataclasses.replace(cfg.env, device="cpu")
ph = [r.meta["phases"] for r in sub.references]
variants = {
    "as is": None,
    "oracle place..release": [(p["place"][0], p["release"][1]) for p in ph],
    "oracle lift..release": [(p["lift"][0], p["release"][1]) for p in ph],
}
base = None
for label, win in variants.items():
    pol = policy if win is None else UprightOracle(policy, win, gain, cfg.sim.wrist_rot_scale)
    res = evaluate(pol, hand, sub, env_cfg, cfg.sim)
    seqs = res["sequences"]
    line = f"{label:<24} train success {res['overall']['success_rate']:5.1f} %  R_err {res['overall']['R_err_all']:.3f} rad"
    print(line, flush=True)
    if base is None:
        base = seqs
        continue
    for a, b in zip(base, seqs):
        if a["success"] != b["success"]:
            print(f"    {a['name']:<16} as is: {'success' if a['success'] else a['ended_by'] + ' @' + str(a['frames_played'])}"
                  f" -> {'success' if b['success'] else b['ended_by'] + ' @' + str(b['frames_played'])}")
