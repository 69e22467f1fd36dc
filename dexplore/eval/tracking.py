"""How closely the robot's fingertips follow the human's, phase by phase of the reference.

Reads the rollouts that :func:`dexplore.eval.rollout.evaluate` records (``record=True``): every
step of each sequence, also past a first violation, so that a failed rollout too has frames in
the late phases. Per phase of the reference, two means over the rollout's steps in that phase:

- ``finger_err_cm``: robot fingertip to the reference MANO fingertip it maps to [cm], mean over
  the fingertips (evaluation's E_finger);
- ``opening_cm``: how much farther the robot's fingertips are from the simulated object's centre
  than the human's are from the reference object's centre [cm], mean over the fingertips;
  negative: the hand is closed tighter on the object than the human's, positive: opened wider.

A phase the rollout has no step in gives None.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .phases import OBJECT_GROUPS
from .report_files import write_report

__all__ = ["TRACKING_PHASES", "format_tracking", "hand_tracking", "rollout_tracking", "write_tracking"]

TRACKING_PHASES = ("lift", "move", "release", "retreat")
"""The phases reported by default: those with the object in hand and after it."""

_KEYS = ("finger_err_cm", "opening_cm")


def rollout_tracking(rollout: dict, phases: dict[str, tuple[int, int]],
                     phase_names: tuple[str, ...] = TRACKING_PHASES) -> dict[str, dict | None]:
    """Phase -> ``{"finger_err_cm", "opening_cm", "steps"}`` of one recorded rollout (its
    ``frames`` (T,), ``fingertips`` / ``ref_fingertips`` (T, F, 3) [m], ``object_pose`` /
    ``ref_object_pose`` (T, 7)); None for a phase that is unlabelled or has no step."""
    frames = np.asarray(rollout["frames"])
    tips, rtips = np.asarray(rollout["fingertips"], np.float64), np.asarray(rollout["ref_fingertips"], np.float64)
    centre = np.asarray(rollout["object_pose"], np.float64)[:, None, :3]
    ref_centre = np.asarray(rollout["ref_object_pose"], np.float64)[:, None, :3]
    err = 100.0 * np.linalg.norm(tips - rtips, axis=-1).mean(-1)
    opening = 100.0 * (np.linalg.norm(tips - centre, axis=-1) - np.linalg.norm(rtips - ref_centre, axis=-1)).mean(-1)
    out: dict[str, dict | None] = {}
    for p in phase_names:
        if p not in phases:
            out[p] = None
            continue
        a, b = phases[p]
        m = (frames >= a) & (frames <= b)
        out[p] = ({"finger_err_cm": float(err[m].mean()), "opening_cm": float(opening[m].mean()), "steps": int(m.sum())}
                  if m.any() else None)
    return out


def _mean(entries: list[dict], phase_names: tuple[str, ...]) -> dict[str, dict | None]:
    """Per phase, the mean over the entries that have it of each key; None where none has it."""
    out = {}
    for p in phase_names:
        have = [e["phases"][p] for e in entries if e["phases"][p] is not None]
        out[p] = {k: float(np.mean([h[k] for h in have])) for k in _KEYS} if have else None
    return out


def hand_tracking(result: dict, phases: dict[str, dict], groups: dict[str, tuple[str, ...]] = OBJECT_GROUPS,
                  phase_names: tuple[str, ...] = TRACKING_PHASES) -> dict:
    """Tracking of every rollout of an ``evaluate(record=True)`` result and its means.

    ``phases``: sequence -> phase labels (:func:`dexplore.eval.phases.corpus_phases`). Returns
    ``{"phases", "rollouts": [{name, success, ended_by, frames_played, phases}], "successes",
    "failures": per-phase means over those rollouts, "groups": group -> {sequences, rollouts,
    successes, phases}}``; a group none of whose sequences was evaluated is left out.
    """
    if len(result["rollouts"]) != len(result["sequences"]):
        raise ValueError("hand_tracking needs the rollouts of evaluate(record=True)")
    entries = []
    for row, ro in zip(result["sequences"], result["rollouts"]):
        entries.append({"name": row["name"], "success": bool(row["success"]), "ended_by": row["ended_by"],
                        "frames_played": int(row["frames_played"]),
                        "phases": rollout_tracking(ro, phases.get(row["name"], {}), phase_names)})
    out = {"phases": list(phase_names), "rollouts": entries}
    for label, keep in (("successes", True), ("failures", False)):
        sel = [e for e in entries if e["success"] == keep]
        out[label] = {"rollouts": len(sel), "phases": _mean(sel, phase_names)}
    out["groups"] = {}
    for g, names in groups.items():
        sel = [e for e in entries if e["name"] in names]
        if sel:
            out["groups"][g] = {"sequences": sorted({e["name"] for e in sel}), "rollouts": len(sel),
                                "successes": sum(e["success"] for e in sel), "phases": _mean(sel, phase_names)}
    return out


def _cells(phases: dict[str, dict | None], names) -> str:
    return "".join(f"{'-':>16}" if phases[p] is None else
                   f"{phases[p]['finger_err_cm']:>9.1f} / {phases[p]['opening_cm']:>4.1f}" for p in names)


def format_tracking(track: dict) -> str:
    """One line per rollout, the means over successes and failures, then one line per group:
    per phase, fingertip error / opening [cm]."""
    names = track["phases"]
    head = "".join(f"{p + ' E / open':>16}" for p in names)
    lines = [f"{'sequence':<18}{'outcome':<20}{head}   (cm)"]
    for e in track["rollouts"]:
        outcome = "OK" if e["success"] else f"{e['ended_by'][:12]} @{e['frames_played']}"
        lines.append(f"{e['name']:<18}{outcome:<20}" + _cells(e["phases"], names))
    for label in ("successes", "failures"):
        if track[label]["rollouts"]:
            head = f"mean of {track[label]['rollouts']} {label}"
            lines.append(f"{head:<38}" + _cells(track[label]["phases"], names))
    if track["groups"]:
        lines.append("by object group (successes / rollouts):")
        for g, d in track["groups"].items():
            head = f"{g} {d['successes']}/{d['rollouts']}"
            lines.append(f"  {head:<36}" + _cells(d["phases"], names))
    return "\n".join(lines)


def write_tracking(out_dir: Path, split: str, track: dict) -> None:
    """``<out>/<split>_tracking.json`` and ``.txt`` (the table of :func:`format_tracking`)."""
    write_report(out_dir, f"{split}_tracking", track, format_tracking(track))
