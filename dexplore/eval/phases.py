"""In which phase of its reference each evaluation rollout stops.

A rollout row is a per-sequence row of :func:`dexplore.eval.rollout.evaluate` (or of its CSV,
read by :func:`dexplore.eval.per_sequence.read_sequence_table`): ``name``, ``success`` (bool),
``frames_played`` (int) and, optionally, ``ended_by``. Phase labels are each reference's
``meta["phases"]``: phase name -> (first frame, last frame), inclusive; the bundled synthetic
corpus has them (approach, close, lift, move, place, release, retreat). A failed rollout is
counted in the phase holding its last played frame, "past the lift" counts the rollouts (successes
included) whose last played frame lies after the lift. A rollout starts at frame 0 and its step t
is judged against reference frame t + 1, so its last played frame is ``frames_played``.
"""

from __future__ import annotations

import collections
from pathlib import Path

from dexplore.data.synthetic.motion import PHASES

from .report_files import write_report

__all__ = ["OBJECT_GROUPS", "corpus_phases", "ended_by_phase", "failure_phases", "format_failure_phases",
           "phase_counts", "phase_of", "write_failure_phases"]

OBJECT_GROUPS = {"plates": ("plate_000", "plate_001", "plate_002"),
                 "tubes and bottles": ("toothpaste_001", "toothpaste_002", "bottle_000", "bottle_002"),
                 "cups": ("cup_000", "cup_001", "cup_002")}
"""Train sequences of the bundled corpus grouped by object shape: the groups on which the policies
with and without RSE differ most (docs/research). Group members missing from a corpus are skipped."""

OUTCOME_ORDER = ("success", *PHASES, "after the last phase", "unlabelled")
"""Order of the outcomes in counts: success, then the phases in time order."""


def corpus_phases(corpus) -> dict[str, dict[str, tuple[int, int]]]:
    """Sequence name -> its phase labels (phase -> (first, last) frame); {} for a sequence without."""
    out = {}
    for r in corpus.references:
        ph = r.meta.get("phases", {}) if isinstance(r.meta, dict) else {}
        out[r.name] = {k: (int(v[0]), int(v[1])) for k, v in ph.items()}
    return out


def phase_of(row: dict, phases: dict[str, dict]) -> str:
    """The phase holding a failed rollout's last played frame; "success", "unlabelled" (no labels)
    or "after the last phase". A sequence missing from ``phases`` raises KeyError naming it."""
    name, last = row["name"], int(row["frames_played"])
    if name not in phases:
        raise KeyError(f"sequence {name!r} is not in the corpus")
    if row["success"]:
        return "success"
    if not phases[name]:
        return "unlabelled"
    return next((p for p, (a, b) in phases[name].items() if a <= last <= b), "after the last phase")


def phase_counts(rows: list[dict], phases: dict[str, dict]) -> tuple[dict[str, int], int]:
    """(rollouts per outcome of :data:`OUTCOME_ORDER`, zero counts left out; rollouts whose last
    played frame lies after the lift)."""
    count: collections.Counter = collections.Counter()
    past_lift = 0
    for r in rows:
        count[phase_of(r, phases)] += 1
        ph = phases[r["name"]]
        if "lift" in ph and int(r["frames_played"]) > ph["lift"][1]:
            past_lift += 1
    return {k: count[k] for k in OUTCOME_ORDER if count[k]}, past_lift


def ended_by_phase(rows: list[dict], phases: dict[str, dict]) -> dict[tuple[str, str], int]:
    """(phase, ended_by) -> count over the failed rollouts, most frequent first."""
    count = collections.Counter((phase_of(r, phases), r.get("ended_by", "")) for r in rows if not r["success"])
    return dict(count.most_common())


def failure_phases(rows: list[dict], phases: dict[str, dict]) -> dict:
    """JSON-ready summary: ``rollouts``, ``outcomes`` (count per outcome), ``past_lift``, and
    ``failed_by_phase_and_limit`` ("phase/limit" -> count) where the rows carry ``ended_by``."""
    counts, past = phase_counts(rows, phases)
    out = {"rollouts": len(rows), "outcomes": counts, "past_lift": past}
    if rows and "ended_by" in rows[0]:
        out["failed_by_phase_and_limit"] = {f"{p}/{e}": n for (p, e), n in ended_by_phase(rows, phases).items()}
    return out


def format_failure_phases(label: str, summary: dict) -> str:
    """Two lines: the outcome counts, and the failures by phase and the limit that ended them."""
    text = (f"{label}: {summary['rollouts']} rollouts; "
            + ", ".join(f"{k} {v}" for k, v in summary["outcomes"].items()) + f"; past the lift {summary['past_lift']}")
    if "failed_by_phase_and_limit" in summary:
        text += "\n  failed, by phase and limit: " + (
            ", ".join(f"{k} {v}" for k, v in summary["failed_by_phase_and_limit"].items()) or "none")
    return text


def write_failure_phases(out_dir: Path, split: str, rows: list[dict], phases: dict[str, dict]) -> dict:
    """``<out>/<split>_phases.json`` and ``.txt``: :func:`failure_phases` of a split's rows."""
    summary = failure_phases(rows, phases)
    write_report(out_dir, f"{split}_phases", summary, format_failure_phases(split, summary))
    return summary
