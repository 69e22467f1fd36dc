"""Can the hand hold this sequence's object at all? A scripted grasp search, no learning.

For each sequence, N parallel worlds start a few frames before the reference hand first touches
the object, with the palm on the reference palm pose (moved by a per-world offset along the palm
normal) and open fingers; the wrist then follows the reference palm (world-frame residuals) and
the fingers ramp to a per-world closure (thumb yaw, thumb pitch, four fingers) from
``close_frames`` before the first reference contact, hold it until the last contact and open.
A world "holds" the object when the object stays within the evaluation's limits of its reference
(position 10 cm, rotation 1.2 rad) through the sequence's end. Any holding world shows that the
grasp is feasible for the hand in this physics; none holding over the grid is evidence (not
proof) against it: compare with sequences that learned policies solve.

    python experiments/grasp_feasibility.py --sequences apple_000 box_000 --out grasp.json
"""

from __future__ import annotations

import itertools
import json

import numpy as np
import warp as wp

wp.config.log_level = wp.LOG_WARNING

from dexplore.assets import load_hand  # noqa: E402
from dexplore.cli.errors import CliParser, fail  # noqa: E402
from dexplore.data.corpus import Corpus, load_corpus  # noqa: E402
from dexplore.data.rotations import quat_conj, quat_mul, quat_rotate, quat_to_axis_angle  # noqa: E402
from dexplore.env import DexploreEnv, EnvConfig  # noqa: E402
from dexplore.sim.config import SimConfig  # noqa: E402

TIPS = [4, 8, 12, 16, 20]


def closure_grid(hand_name: str, kind: str = "closures") -> list[tuple[np.ndarray, np.ndarray, bool]]:
    """Per world: (finger action targets (A,), palm offset in the palm frame (3,) [m], thumb yaw
    pre-shaped from the start). "closures": 24 closures, the palm on its reference or 1.5 cm
    along its normal; "palm": 4 closures, palm moved along its normal and the finger axis, the
    thumb opposed from the start or not."""
    if hand_name != "inspire":
        fail("grasp_feasibility.py", "the closure grid is written for the Inspire hand's 6 channels")
    grid = []
    # channels: thumb yaw, thumb pitch, index, middle, ring, pinky; -1 open, +1 closed
    # palm frame: +x the palm normal (the side the fingers curl to), +z along the fingers
    if kind == "closures":
        for yaw, pitch, fingers, dx in itertools.product((-1.0, 0.0, 1.0), (0.0, 1.0), (0.3, 1.0), (0.0, 0.015)):
            grid.append((np.array([yaw, pitch, fingers, fingers, fingers, fingers], np.float32),
                         np.array([dx, 0.0, 0.0]), False))
    else:
        for pre, (pitch, fingers), dx, dz in itertools.product((False, True), ((1.0, 1.0), (0.5, 0.6)), (0.0, 0.015),
                                                                (-0.02, 0.0, 0.02)):
            grid.append((np.array([1.0, pitch, fingers, fingers, fingers, fingers], np.float32),
                         np.array([dx, 0.0, dz]), pre))
    return grid


def run_sequence(hand, ref, grid, substeps: int, close_frames: int, lead: int, before: int,
                 sim_overrides: dict | None = None) -> dict:
    """The search on one sequence; ``sim_overrides`` (`SimConfig` fields) change its physics."""
    n = len(grid)
    env = DexploreEnv(hand, Corpus((ref,)), EnvConfig(hand=hand.name, world_count=n, device="cpu"),
                      SimConfig(world_count=n, substeps=substeps, wrist_frame="world", randomize=False,
                                **(sim_overrides or {})),
                      world_sequences=np.zeros(n, int))
    w, bank = env.world, env.bank
    length = int(bank.lengths[0])
    touch = bank.contact[0, :length][:, TIPS].max(-1) > 0
    first, last = int(np.flatnonzero(touch)[0]), int(np.flatnonzero(touch)[-1])
    start = max(0, first - close_frames - before)
    root = bank.root_pose[0].astype(np.float64)
    offs = np.stack([o for _, o, _ in grid])
    pre = np.array([p for _, _, p in grid])

    def palm_target(f):
        p = root[f, :3] + quat_rotate(np.broadcast_to(root[f, 3:], (n, 4)), offs)
        return np.concatenate([p, np.broadcast_to(root[f, 3:], (n, 4))], -1)

    lo, hi = w.layout.finger_lower, w.layout.finger_upper
    fq = np.tile(np.clip(0.0, lo, hi), (n, 1))
    yaw = w.layout.actuated_finger[0]  # thumb yaw's finger slot
    fq[pre, yaw] = hi[yaw]
    obj = np.tile(bank.obj_pose[0, start], (n, 1))
    w.reset(np.ones(n, bool), palm_target(start), fq, obj)
    closed = np.stack([g for g, _, _ in grid])
    ok = np.ones(n, bool)
    played = np.zeros(n, int)
    lift = np.zeros(n)
    z0 = float(bank.obj_pose[0, start, 2])
    for f in range(start, length - 1):
        tgt = palm_target(min(f + lead, length - 1))
        cur = w.wrist_pose.numpy().astype(np.float64)
        a = np.zeros((n, env.num_actions), np.float32)
        a[:, :3] = (tgt[:, :3] - cur[:, :3]) / w.cfg.wrist_pos_scale
        a[:, 3:6] = quat_to_axis_angle(quat_mul(tgt[:, 3:], quat_conj(cur[:, 3:]))) / w.cfg.wrist_rot_scale
        ramp = np.clip((f - (first - close_frames)) / close_frames, 0.0, 1.0) if f <= last else 0.0
        a[:, 6:] = -1.0 + (closed + 1.0) * ramp
        a[pre, 6] = 1.0 if f <= last else -1.0
        w.actions.assign(np.clip(a, -1.0, 1.0))
        w.step()
        po = w.object_pose.numpy().astype(np.float64)
        ref_o = bank.obj_pose[0, f + 1].astype(np.float64)
        e_p = np.linalg.norm(po[:, :3] - ref_o[:3], axis=1)
        e_r = np.linalg.norm(quat_to_axis_angle(quat_mul(po[:, 3:], quat_conj(np.broadcast_to(ref_o[3:], (n, 4))))), axis=1)
        ok &= (e_p <= 0.10) & (e_r <= 1.2) & (w.diverged.numpy() == 0)
        played += ok
        lift = np.maximum(lift, np.where(ok, po[:, 2] - z0, lift))
    ref_lift = float(bank.obj_pose[0, start:length, 2].max() - z0)
    best = int(np.argmax(played + lift))
    return {"name": ref.name, "frames": length, "start": start, "first_contact": first, "last_contact": last,
            "ref_lift_cm": 100 * ref_lift, "held": int(ok.sum()), "worlds": n,
            "best_frames_played": int(played[best]), "best_lift_cm": float(100 * lift[best]),
            "best_closure": closed[best].tolist(), "best_offset_m": offs[best].tolist(), "best_preshaped": bool(pre[best]),
            "frames_played": played.tolist(), "lift_cm": (100 * lift).round(2).tolist(),
            "held_worlds": np.flatnonzero(ok).tolist()}


def main() -> None:
    p = CliParser(description=__doc__.splitlines()[0])
    p.add_argument("--hand", default="inspire")
    p.add_argument("--sequences", nargs="+", required=True)
    p.add_argument("--substeps", type=int, default=4)
    p.add_argument("--close-frames", type=int, default=6)
    p.add_argument("--before", type=int, default=4, help="frames of approach before the closing starts")
    p.add_argument("--lead", type=int, default=1)
    p.add_argument("--grid", choices=("closures", "palm"), default="closures", help="see closure_grid")
    p.add_argument("--out", default=None)
    a = p.parse_args()
    hand, corpus = load_hand(a.hand), load_corpus()
    grid = closure_grid(a.hand, a.grid)
    rows = []
    for name in a.sequences:
        r = run_sequence(hand, corpus.get(name), grid, a.substeps, a.close_frames, a.lead, a.before)
        rows.append(r)
        print(f"{name:<16} held {r['held']:>2}/{r['worlds']}  best: played {r['best_frames_played']:>3} of "
              f"{r['frames'] - 1 - r['start']} frames, lift {r['best_lift_cm']:5.1f} cm (ref {r['ref_lift_cm']:.1f}), "
              f"closure {r['best_closure']} offset {r['best_offset_m']} preshaped {r['best_preshaped']}", flush=True)
        if a.out:
            with open(a.out, "w") as fh:
                json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
