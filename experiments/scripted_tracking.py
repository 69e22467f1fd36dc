"""A scripted tracker as a sanity check of the task (no learning): the wrist follows the
reference palm pose through the residual action, every finger closes while the reference
hand is in contact with the object and opens otherwise. Reports the Table 1 metrics, so a
policy that learns nothing can be told apart from a task that cannot be done.

    python experiments/scripted_tracking.py --hand inspire --sequences box_000 cylinder_000
"""

from __future__ import annotations

import json

import numpy as np
import torch
import warp as wp

wp.config.log_level = wp.LOG_WARNING

from dexplore.assets import load_hand  # noqa: E402
from dexplore.cli.errors import CliParser  # noqa: E402
from dexplore.data.corpus import Corpus, load_corpus  # noqa: E402
from dexplore.data.rotations import quat_conj, quat_mul, quat_to_axis_angle  # noqa: E402
from dexplore.env import EnvConfig  # noqa: E402
from dexplore.eval.rollout import evaluate  # noqa: E402
from dexplore.sim.config import SimConfig  # noqa: E402


class ScriptedTracker:
    """obs -> action from the env's reference bank and read-outs (host-side; a diagnostic)."""

    def __init__(self, lead: int = 1, close_frames: int = 6):
        self.lead, self.close_frames = lead, close_frames

    def bind(self, env) -> None:
        self.env = env
        cfg = env.world.cfg
        close_frames = self.close_frames
        self.pos_scale, self.rot_scale = cfg.wrist_pos_scale, cfg.wrist_rot_scale
        tips = [4, 8, 12, 16, 20]
        # closure: 1 from `close_frames` before the reference fingertips touch until they let go
        c = env.bank.contact[:, :, tips].max(-1) > 0
        self.close = np.zeros_like(c, dtype=np.float32)
        for s in range(c.shape[0]):
            idx = np.flatnonzero(c[s])
            if idx.size:
                self.close[s, max(0, idx[0] - close_frames): idx[-1] + 1] = 1.0

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        env = self.env
        seq = env.seq.numpy()
        frame = env.frame.numpy()
        f = np.minimum(frame + self.lead, env.bank.lengths[seq] - 1)
        target = env.bank.root_pose[seq, f]
        cur = env.world.wrist_pose.numpy()
        a = np.zeros((env.num_envs, env.num_actions), np.float32)
        a[:, :3] = (target[:, :3] - cur[:, :3]) / self.pos_scale
        a[:, 3:6] = quat_to_axis_angle(quat_mul(target[:, 3:], quat_conj(cur[:, 3:]))) / self.rot_scale
        a[:, 6:] = -1.0 + 2.0 * self.close[seq, f][:, None]
        return torch.as_tensor(np.clip(a, -1.0, 1.0), device=obs.device)


def main() -> None:
    p = CliParser(description=__doc__.splitlines()[0])
    p.add_argument("--hand", default="inspire")
    p.add_argument("--sequences", nargs="*", default=None, help="sequence names (default: the whole train split)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--substeps", type=int, default=4)
    p.add_argument("--out", default=None)
    a = p.parse_args()
    corpus = load_corpus()
    sub = Corpus(tuple(corpus.get(n) for n in a.sequences)) if a.sequences else corpus.split("train")
    res = evaluate(ScriptedTracker(), load_hand(a.hand), sub, EnvConfig(hand=a.hand, device=a.device, action_smoothing=1.0),
                   SimConfig(world_count=1, substeps=a.substeps, wrist_frame="world"))
    for r in res["sequences"]:
        print(f"{r['name']:<16} success {r['success']!s:<5} played {r['frames_played']:>4}/{r['frames_total']:<4} "
              f"T_err {r['translation_err_cm']:6.2f} cm  R_err {r['rotation_err_rad']:.3f}  E_finger {r['finger_err_cm']:.2f} cm")
    print(json.dumps(res["overall"], indent=1))
    if a.out:
        with open(a.out, "w") as f:
            json.dump({"overall": res["overall"], "sequences": res["sequences"]}, f, indent=1)


if __name__ == "__main__":
    main()
