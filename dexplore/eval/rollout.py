"""Deterministic evaluation rollouts of a policy over every sequence of a corpus split.

One world per sequence, each started at frame 0 with the palm initialization, domain
randomization off, the policy's mean action; the env's own early terminations are off
and the metrics of :mod:`dexplore.eval.metrics` judge each rollout.
"""

from __future__ import annotations

import csv
import json
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch

from .metrics import SuccessCriteria, aggregate, frame_errors, sequence_result

__all__ = ["evaluate", "write_eval", "table1_markdown"]


@torch.no_grad()
def evaluate(policy, hand, corpus, env_cfg, sim_cfg, criteria: SuccessCriteria = SuccessCriteria(),
             record: bool = False) -> dict:
    """Roll ``policy`` (raw obs -> action) out on every sequence of ``corpus``.

    A ``policy`` with a ``bind(env)`` method is given the evaluation env before the first step
    (scripted controllers read the reference from it).

    Returns ``{"overall": Table-1 row, "sequences": [per-sequence dicts], "rollouts": ...}``;
    with ``record``, ``rollouts`` holds per-sequence arrays (object pose, fingertips, frames)
    for the viewer/export.
    """
    from dexplore.env import DexploreEnv

    criteria.validate()
    refs = list(corpus.references)
    n = len(refs)
    env_cfg = replace(env_cfg, world_count=n)
    sim_cfg = replace(sim_cfg, randomize=False)
    env = DexploreEnv(hand, corpus, env_cfg, sim_cfg, world_sequences=np.arange(n))
    obs = env.reset_for_evaluation(np.arange(n))
    if hasattr(policy, "bind"):
        policy.bind(env)
    bank, w = env.bank, env.world
    lengths = bank.lengths
    steps = int(lengths.max()) - 1
    views = w.torch_views()
    obj_pose, kps = views["object_pose"], views["keypoints"]
    tips = env.fingertip_cols
    frames = np.zeros((steps, n), np.int64)
    obj = np.zeros((steps, n, 7), np.float32)
    tip_pos = np.zeros((steps, n, len(tips), 3), np.float32)
    diverged = np.zeros(n, bool)
    for t in range(steps):
        obs, _, _, _ = env.step(policy(obs))
        frames[t] = env.frame_tensor().cpu().numpy()
        obj[t] = obj_pose.cpu().numpy()
        tip_pos[t] = kps[:, tips].cpu().numpy()
        diverged |= views["diverged"].cpu().numpy().astype(bool)
    rows, results, errs, rollouts = [], [], [], []
    for i, ref in enumerate(refs):
        played = int(lengths[i]) - 1
        f = frames[:played, i]
        ref_obj = bank.obj_pose[i, f]
        ref_tips = bank.keypoints[i][f][:, env.fingertip_mano]
        e = frame_errors(obj[:played, i, :3], obj[:played, i, 3:], ref_obj[:, :3], ref_obj[:, 3:],
                         tip_pos[:played, i], ref_tips)
        r = sequence_result(ref.name, e, played, criteria, diverged=bool(diverged[i]))
        rows.append({**asdict(r), "object": ref.object_id, "rotation_err_rad": r.rotation_err,
                     "translation_err_cm": 100 * r.translation_err, "finger_err_cm": 100 * r.finger_err})
        results.append(r)
        errs.append(e)
        if record:
            rollouts.append({"name": ref.name, "frames": f, "object_pose": obj[:played, i],
                             "fingertips": tip_pos[:played, i]})
    return {"overall": aggregate(results, errs), "sequences": rows, "rollouts": rollouts,
            "criteria": asdict(criteria)}


def table1_markdown(splits: dict[str, dict], hand: str, method: str) -> str:
    """The paper's Table 1 layout: each error as "over successful rollouts / over all frames"."""
    head = ("| Embodiment | Split | Method | R_err (rad) | T_err (cm) | E_finger (cm) | Success (%) |\n"
            "|---|---|---|---|---|---|---|")
    def f(v: float, digits: int) -> str:
        return "-" if v != v else f"{v:.{digits}f}"  # NaN: no successful rollout to average over

    lines = [head]
    for split, o in splits.items():
        lines.append(f"| {hand} | {split} | {method} | {f(o['R_err_success'], 3)} / {f(o['R_err_all'], 3)} | "
                     f"{f(o['T_err_success'], 2)} / {f(o['T_err_all'], 2)} | "
                     f"{f(o['E_finger_success'], 2)} / {f(o['E_finger_all'], 2)} | {o['success_rate']:.1f} |")
    return "\n".join(lines)


def write_eval(out_dir: Path, split: str, result: dict) -> None:
    """``<out>/<split>.json`` (overall + per sequence) and ``<out>/<split>.csv`` (per sequence)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / f"{split}.json").write_text(json.dumps(
        {"overall": result["overall"], "sequences": result["sequences"], "criteria": result["criteria"]}, indent=1))
    with open(out_dir / f"{split}.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(result["sequences"][0]))
        wr.writeheader()
        wr.writerows(result["sequences"])
