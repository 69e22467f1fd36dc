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
from .vision import VisionCriteria, vision_result, vision_summary

__all__ = ["evaluate", "write_eval", "table1_markdown", "table2_markdown", "repeat_spread"]


@torch.no_grad()
def evaluate(policy, hand, corpus, env_cfg, sim_cfg, criteria: SuccessCriteria = SuccessCriteria(),
             record: bool = False, repeats: int = 1, perturb: float = 0.0, seed: int = 0,
             vision: VisionCriteria = VisionCriteria()) -> dict:
    """Roll ``policy`` (raw obs -> action) out on every sequence of ``corpus``.

    A ``policy`` with a ``bind(env)`` method is given the evaluation env before the first step
    (scripted controllers read the reference from it).

    ``repeats`` > 1 plays every sequence that many times in one batch (rollout ``r`` of sequence
    ``i`` is world ``r * n + i``). Repeat 0 starts as a single evaluation does; every other repeat
    starts with its palm moved by a uniform random offset within a ball of radius ``perturb`` [m]
    (drawn from ``seed``). Contact-rich rollouts are chaotic (the same policy succeeds on a few
    sequences more or fewer when only the batch or the device changes), so the mean over repeats
    is a steadier figure than one rollout per sequence. The overall row then pools every rollout
    and adds ``success_rate_per_repeat`` and its standard error ``success_rate_sem``, and the
    spread of the repeats' hands: ``fingertip_spread_cm``, the fingertips' distance from their mean
    over the repeats of a sequence (root mean square over repeats, mean over fingertips, steps and
    sequences). A policy with ``stochastic_per_world`` set (a student drawing a latent per world)
    plays different rollouts from identical starts, so its repeats may go without a palm offset:
    they are then its latent samples.

    A rollout in which MuJoCo Warp dropped contacts or constraint rows for want of buffer space
    (`HandObjectWorld.overflow`) is marked ``overflowed``, and the overall row counts them as
    ``overflowed_rollouts``: its physics was not the task's (raise `SimConfig.nconmax` / `njmax`).

    Every rollout also gets the vision metrics of :mod:`dexplore.eval.vision` (``contact_ratio``
    [%], ``vision_success``), pooled in the overall row as ``contact_ratio`` and
    ``vision_success_rate`` [%].

    Returns ``{"overall": Table-1 row, "sequences": [per-rollout dicts], "rollouts": ...}``;
    with ``record``, ``rollouts`` holds per-rollout arrays over every step of the sequence (also
    past the rollout's first violation): ``frames`` (the reference frame of each step),
    ``object_pose`` (T, 7) and ``fingertips`` (T, F, 3) of the simulation, and the reference's
    ``ref_object_pose`` and ``ref_fingertips`` at those frames (the inputs of
    :func:`dexplore.eval.metrics.frame_errors`), for the viewer, export and diagnostics; and from the
    start state on (frames 0..played), ``root_pose``, ``joint_q``, ``keypoints``, ``object_pose_from_0``
    and ``human_fingertips`` (:mod:`dexplore.eval.export_references`). Object poses are the sim's,
    about the object's volume centroid; ``object_file_origin`` (3,) is where the mesh file's origin
    sits in that frame [m].

    A strict tracker's corpus (``RobotCorpus``) is judged against the human fingertips its robot
    references keep (E_finger), and its object trajectory.
    """
    from dexplore.env import DexploreEnv

    criteria.validate()
    if repeats < 1:
        raise ValueError(f"evaluate: repeats must be >= 1, got {repeats}")
    stochastic = bool(getattr(policy, "stochastic_per_world", False))
    if perturb < 0 or (repeats > 1 and perturb == 0 and not stochastic):
        raise ValueError(f"evaluate: repeats > 1 need a palm perturbation > 0 [m] (identical copies play "
                         f"identical rollouts), got perturb={perturb}")
    refs = list(corpus.references)
    robots = getattr(corpus, "robot", None)  # a strict tracker's robot references (dexplore.env.strict)
    m = len(refs)
    n = m * repeats
    seqs = np.tile(np.arange(m), repeats)
    env_cfg = replace(env_cfg, world_count=n)
    sim_cfg = replace(sim_cfg, randomize=False)
    env = DexploreEnv(hand, corpus, env_cfg, sim_cfg, world_sequences=seqs)
    offset = None
    if repeats > 1:
        rng = np.random.default_rng(seed)
        direction = rng.normal(size=(n, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        offset = direction * perturb * rng.uniform(size=(n, 1)) ** (1.0 / 3.0)  # uniform in the ball
        offset[:m] = 0.0
    obs = env.reset_for_evaluation(seqs, palm_offset=offset)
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
    touch = np.zeros((steps, n), bool)
    obj_speed = np.zeros((steps, n), np.float32)
    start_z = obj_pose[:, 2].cpu().numpy().copy()
    diverged = np.zeros(n, bool)  # within each world's own sequence: later steps are not judged
    overflowed = np.zeros(n, bool)  # MuJoCo Warp dropped contacts or rows of the world (same window)
    judged_steps = lengths[seqs] - 1
    if record:  # the robot's own state per step (frame 0: the start), for the robot-reference export
        J, K = views["joint_q"].shape[1], views["keypoints"].shape[1]
        root_q, joint_q, kp_all = (np.zeros((steps + 1, n, 7), np.float32), np.zeros((steps + 1, n, J), np.float32),
                                   np.zeros((steps + 1, n, K, 3), np.float32))
        obj0 = obj_pose.cpu().numpy().copy()
        root_q[0], joint_q[0], kp_all[0] = (views["wrist_pose"].cpu().numpy(), views["joint_q"].cpu().numpy(),
                                            kps.cpu().numpy())
    for t in range(steps):
        obs, _, _, _ = env.step(policy(obs))
        frames[t] = env.frame_tensor().cpu().numpy()
        obj[t] = obj_pose.cpu().numpy()
        tip_pos[t] = kps[:, tips].cpu().numpy()
        touch[t] = (views["contacts"] > 0).any(dim=1).cpu().numpy()
        obj_speed[t] = views["object_vel"][:, :3].norm(dim=1).cpu().numpy()
        diverged |= views["diverged"].cpu().numpy().astype(bool) & (t < judged_steps)
        overflowed |= (views["overflow"] != 0).cpu().numpy() & (t < judged_steps)
        if record:
            root_q[t + 1], joint_q[t + 1] = views["wrist_pose"].cpu().numpy(), views["joint_q"].cpu().numpy()
            kp_all[t + 1] = kps.cpu().numpy()
    vision.validate()
    visions = []
    rows, results, errs, rollouts = [], [], [], []
    for col in range(n):
        i, rep = col % m, col // m
        ref = refs[i]
        played = int(lengths[i]) - 1
        f = frames[:played, col]
        ref_obj = bank.obj_pose[i, f]
        human_tips = bank.keypoints[i][:, env.fingertip_mano]
        if robots is not None and np.isfinite(robots[i].human_fingertips).all():
            # the strict tracker's bank holds the robot reference's keypoints; E_finger is the human's
            human_tips = robots[i].human_fingertips[np.minimum(np.arange(bank.frames_max), robots[i].num_frames - 1)]
        ref_tips = human_tips[f]
        e = frame_errors(obj[:played, col, :3], obj[:played, col, 3:], ref_obj[:, :3], ref_obj[:, 3:],
                         tip_pos[:played, col], ref_tips)
        r = sequence_result(ref.name, e, played, criteria, diverged=bool(diverged[col]))
        v = vision_result(touch[:played, col], obj[:played, col, 2], obj_speed[:played, col], float(start_z[col]),
                          env.control_dt, vision, diverged=bool(diverged[col]))
        visions.append(v)
        row = {**asdict(r), "object": ref.object_id, "rotation_err_rad": r.rotation_err,
               "translation_err_cm": 100 * r.translation_err, "finger_err_cm": 100 * r.finger_err,
               "contact_ratio": 100 * v.contact_ratio, "contact_hold_s": v.longest_hold_s,
               "vision_success": v.success, "overflowed": bool(overflowed[col])}
        if repeats > 1:
            row["repeat"] = rep
        rows.append(row)
        results.append(r)
        errs.append(e)
        if record:
            rollouts.append({"name": ref.name, "frames": f, "object_pose": obj[:played, col],
                             "fingertips": tip_pos[:played, col], "ref_object_pose": ref_obj,
                             "ref_fingertips": ref_tips,
                             # frames 0..played: the start state, then every step's
                             "root_pose": root_q[:played + 1, col], "joint_q": joint_q[:played + 1, col],
                             "keypoints": kp_all[:played + 1, col],
                             "object_pose_from_0": np.concatenate([obj0[None, col], obj[:played, col]]),
                             "object_file_origin": np.asarray(env.objects[int(bank.object_of_seq[i])].file_origin),
                             "human_fingertips": human_tips[:played + 1]})
    overall = aggregate(results, errs)
    overall.update(vision_summary(visions))
    overall["sequences"] = m
    overall["overflowed_rollouts"] = int(overflowed.sum())
    if repeats > 1:
        per = [100.0 * float(np.mean([r.success for r in results[k * m:(k + 1) * m]])) for k in range(repeats)]
        overall.update({"rollouts": n, "repeats": repeats, "perturb_m": perturb, "success_rate_per_repeat": per,
                        "success_rate_sem": float(np.std(per, ddof=1) / np.sqrt(repeats)),
                        "fingertip_spread_cm": 100.0 * repeat_spread(tip_pos, lengths[:m] - 1, repeats)})
    return {"overall": overall, "sequences": rows, "rollouts": rollouts, "criteria": asdict(criteria),
            "fps": 1.0 / env.control_dt, "vision_criteria": asdict(vision)}



def repeat_spread(tips: np.ndarray, played: np.ndarray, repeats: int) -> float:
    """How far the repeats of a sequence spread [m]: ``tips`` (T, R * M, F, 3) fingertip positions
    (rollout r of sequence i in column r * M + i), ``played`` (M,) steps of each sequence. Per
    sequence, step and fingertip: the root mean square distance of the R repeats from their mean;
    averaged over fingertips and played steps, then over sequences."""
    m = len(played)
    per_seq = []
    for i in range(m):
        x = tips[:int(played[i]), i::m][:, :repeats].astype(np.float64)  # (T, R, F, 3)
        dev = x - x.mean(axis=1, keepdims=True)
        per_seq.append(float(np.sqrt((dev ** 2).sum(-1).mean(axis=1)).mean()))
    return float(np.mean(per_seq))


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


def table2_markdown(splits: dict[str, dict], hand: str, method: str) -> str:
    """The paper's Table 2 layout: vision success and contact ratio (:mod:`dexplore.eval.vision`)."""
    lines = ["| Embodiment | Split | Method | Success (%) | Contact Ratio (%) |", "|---|---|---|---|---|"]
    for split, o in splits.items():
        lines.append(f"| {hand} | {split} | {method} | {o['vision_success_rate']:.1f} | {o['contact_ratio']:.1f} |")
    return "\n".join(lines)


def write_eval(out_dir: Path, split: str, result: dict) -> None:
    """``<out>/<split>.json`` (overall + per sequence) and ``<out>/<split>.csv`` (per sequence)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / f"{split}.json").write_text(json.dumps(
        {"overall": result["overall"], "sequences": result["sequences"], "criteria": result["criteria"],
         "vision_criteria": result.get("vision_criteria")}, indent=1))
    with open(out_dir / f"{split}.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(result["sequences"][0]))
        wr.writeheader()
        wr.writerows(result["sequences"])
