"""The RSE envelopes of a run's scope state, by object group and phase of the reference.

A scope state is the env's ``scopes.state_dict()`` (in a training checkpoint, or ``scopes.pt`` as
``dexplore.cli.plot.export_scopes`` writes it): per sequence and frame the envelopes ``kappa``
(S, F, 5) of criteria I-V [m, m, rad, m, contact pairs], the decayed ``visits`` (S, F), ``fails``
(S, F, 5: episodes ended at the frame on each criterion) and ``rollouts`` (S, F, 2: finished
rollouts through the frame, and those of them that failed), ``lengths`` and ``sequence_names``.
Per group and phase, over the group's frames of that phase:

- ``kappa``: the mean envelope of each criterion, in cm / cm / rad / cm / pairs;
- ``failed_pct``: the share of the finished rollouts through those frames that failed [%]
  (N_fail / N_total, the ratio the adaptive envelopes are computed from);
- ``ended_per_100_visits``: the episodes ended there on each criterion per 100 visits.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .phases import OBJECT_GROUPS
from .report_files import write_report
from .tracking import TRACKING_PHASES

__all__ = ["KAPPA_UNIT", "envelopes_by_phase", "format_envelopes", "write_envelopes"]

KAPPA_UNIT = np.array([100.0, 100.0, 1.0, 100.0, 1.0])
"""Scale of the envelopes I-V to their reported units (cm, cm, rad, cm, pairs)."""


def _np(x) -> np.ndarray:
    return x.cpu().numpy() if hasattr(x, "cpu") else np.asarray(x)


def envelopes_by_phase(scopes: dict, phases: dict[str, dict], groups: dict[str, tuple[str, ...]] = OBJECT_GROUPS,
                       phase_names: tuple[str, ...] = TRACKING_PHASES, fixed=None, source: str = "") -> dict:
    """``{"rse", "updates", "fixed_kappa", "groups": {group: {phase: {"frames", "kappa",
    "failed_pct", "ended_per_100_visits"}}}}``; the groups are ``groups`` and "all" (every sequence
    of the state). A phase past a sequence's end is cut at it; a group or phase without frames is
    left out. ``fixed``: the fixed envelopes of training without RSE (SI units), reported beside."""
    names = list(scopes["sequence_names"])
    kappa = _np(scopes["kappa"]) * KAPPA_UNIT
    visits, fails, rollouts = _np(scopes["visits"]), _np(scopes["fails"]), _np(scopes["rollouts"])
    lengths = _np(scopes["lengths"])
    out = {"source": source, "rse": bool(scopes.get("rse", True)), "updates": int(scopes.get("updates", 0)),
           "fixed_kappa": None if fixed is None else (np.asarray(fixed) * KAPPA_UNIT).tolist(), "groups": {}}
    for g, members in {**groups, "all": tuple(names)}.items():
        per_phase = {}
        for ph in phase_names:
            idx = []
            for n in members:
                if n in names and ph in phases.get(n, {}):
                    i = names.index(n)
                    a, b = phases[n][ph]
                    b = min(b, int(lengths[i]) - 1)
                    idx += [(i, f) for f in range(a, b + 1)]
            if not idx:
                continue
            s, f = np.array(idx).T
            v, fl, r = visits[s, f], fails[s, f], rollouts[s, f]
            per_phase[ph] = {"frames": len(idx), "kappa": kappa[s, f].mean(0).tolist(),
                             "failed_pct": 100.0 * float(r[:, 1].sum()) / max(float(r[:, 0].sum()), 1e-9),
                             "ended_per_100_visits": (100.0 * fl.sum(0) / max(float(v.sum()), 1e-9)).tolist()}
        if per_phase:
            out["groups"][g] = per_phase
    return out


def format_envelopes(res: dict) -> str:
    """One line per group and phase: mean envelopes, failed share, ended per 100 visits."""
    lines = [f"{'RSE' if res['rse'] else 'w/o RSE'}, {res['updates']} updates; kappa I [cm] / II [cm] / III [rad] / "
             f"IV [cm] / V [pairs]; finished rollouts through the frames that failed [%]; episodes ended there "
             f"on I / II / III / IV / V per 100 visits"]
    if res["fixed_kappa"] is not None:
        lines.append("fixed envelopes without RSE: " + " / ".join(f"{x:.2f}" for x in res["fixed_kappa"]))
    for g, per in res["groups"].items():
        for ph, d in per.items():
            lines.append(f"  {g:18s} {ph:8s} kappa {' / '.join(f'{x:5.2f}' for x in d['kappa'])}   "
                         f"failed {d['failed_pct']:5.1f} %   ended "
                         + " / ".join(f"{x:4.1f}" for x in d["ended_per_100_visits"]))
    return "\n".join(lines)


def write_envelopes(out_dir: Path, res: dict) -> None:
    """``<out>/envelopes.json`` and ``.txt`` (the table of :func:`format_envelopes`)."""
    write_report(out_dir, "envelopes", res, format_envelopes(res))
