"""Several policies side by side, one row per sequence, from their `dexplore-eval` tables.

Each table is a split's per-sequence CSV (``RUN/eval/<split>.csv``: one row per rollout, several
per sequence for a ``--repeats K`` evaluation). A cell holds a policy's successes over its
rollouts of the sequence and, where some failed, the phase most of its failures stop in
(:mod:`dexplore.eval.phases`) and the mean number of frames they played. "best of" pools every
sequence at its best policy's success rate: what a policy as good as the best one on every
sequence would reach.
"""

from __future__ import annotations

import collections
import csv
from pathlib import Path

from .errors import EvalInputError
from .phases import failure_phases, format_failure_phases, phase_of
from .report_files import write_report

__all__ = ["best_of", "compare", "format_per_sequence", "per_sequence", "read_sequence_table", "write_compare"]

_COLUMNS = ("name", "success", "frames_played")


def read_sequence_table(path: Path, phases: dict[str, dict]) -> list[dict]:
    """The rows of a `dexplore-eval` per-sequence CSV, ``success`` as bool and ``frames_played``
    as int. A missing file, a missing column, a bad value or a sequence ``phases`` (the corpus)
    lacks raises :class:`EvalInputError` naming the file (and line)."""
    path = Path(path)
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as e:
        raise EvalInputError(f"{path}: cannot read it ({e.strerror or e})") from None
    missing = set(_COLUMNS) - set(rows[0] if rows else ())
    if missing:
        raise EvalInputError(f"{path}: not a dexplore-eval per-sequence CSV (no column {', '.join(sorted(missing))})")
    out = []
    for i, r in enumerate(rows, start=2):  # line 1 is the header
        if r["name"] not in phases:
            raise EvalInputError(f"{path}:{i}: sequence {r['name']!r} is not in the corpus "
                                 f"(evaluated on another corpus? pass --corpus)")
        if not (r["frames_played"] or "").isdigit():
            raise EvalInputError(f"{path}:{i}: frames_played must be a whole number, got {r['frames_played']!r}")
        if r["success"] not in ("True", "False"):
            raise EvalInputError(f"{path}:{i}: success must be True or False, got {r['success']!r}")
        out.append({**r, "success": r["success"] == "True", "frames_played": int(r["frames_played"])})
    return out


def per_sequence(tables: dict[str, list[dict]], phases: dict[str, dict]) -> dict[str, dict[str, dict]]:
    """sequence -> label -> ``{"successes", "rollouts", "stop_phase", "stop_frames"}``: the phase
    most of its failures stop in and the mean frames they played ("" / None without failures).
    Sequences in the order first met; a sequence missing from a table has no entry for it."""
    out: dict[str, dict[str, dict]] = {}
    for label, rows in tables.items():
        by_seq: dict[str, list[dict]] = {}
        for r in rows:
            by_seq.setdefault(r["name"], []).append(r)
        for name, rs in by_seq.items():
            failed = [r for r in rs if not r["success"]]
            stops = collections.Counter(phase_of(r, phases) for r in failed)
            out.setdefault(name, {})[label] = {
                "successes": len(rs) - len(failed), "rollouts": len(rs),
                "stop_phase": stops.most_common(1)[0][0] if stops else "",
                "stop_frames": sum(r["frames_played"] for r in failed) / len(failed) if failed else None}
    return out


def best_of(table: dict[str, dict[str, dict]]) -> tuple[int, int]:
    """(successes, rollouts) pooled over the sequences, each at its best table's success rate."""
    won = total = 0
    for cells in table.values():
        best = max(cells.values(), key=lambda c: c["successes"] / c["rollouts"])
        won, total = won + best["successes"], total + best["rollouts"]
    return won, total


def compare(tables: dict[str, list[dict]], phases: dict[str, dict]) -> dict:
    """JSON-ready comparison: ``labels``, ``per_sequence`` (:func:`per_sequence`), ``totals``
    (label -> successes, rollouts, success_rate [%]), ``best_of`` and each table's failure phases."""
    table = per_sequence(tables, phases)
    totals = {}
    for lab in tables:
        ok = sum(c[lab]["successes"] for c in table.values() if lab in c)
        n = sum(c[lab]["rollouts"] for c in table.values() if lab in c)
        totals[lab] = {"successes": ok, "rollouts": n, "success_rate": 100.0 * ok / n if n else float("nan")}
    won, total = best_of(table)
    return {"labels": list(tables), "per_sequence": table, "totals": totals,
            "best_of": {"successes": won, "rollouts": total, "success_rate": 100.0 * won / total},
            "failure_phases": {lab: failure_phases(rows, phases) for lab, rows in tables.items()}}


def _cell(c: dict | None) -> str:
    if c is None:
        return "-"
    text = f"{c['successes']}/{c['rollouts']}"
    if c["stop_frames"] is not None:
        text += f" {c['stop_phase']}@{c['stop_frames']:.0f}"
    return text


def format_per_sequence(result: dict) -> str:
    """The table of :func:`compare`: a header, one line per sequence, the totals, "best of", then
    each table's failure phases."""
    labels = result["labels"]
    w = max(18, *(len(lab) + 2 for lab in labels))
    lines = [f"{'sequence':<18}" + "".join(f"{lab:>{w}}" for lab in labels)
             + "   (successes / rollouts, phase most failures stop in @ mean frames they played)"]
    for name, cells in result["per_sequence"].items():
        lines.append(f"{name:<18}" + "".join(f"{_cell(cells.get(lab)):>{w}}" for lab in labels))
    t = result["totals"]
    total = [f"{t[lab]['successes']}/{t[lab]['rollouts']} ({t[lab]['success_rate']:.1f} %)" for lab in labels]
    lines.append(f"{'all':<18}" + "".join(f"{c:>{w}}" for c in total))
    b = result["best_of"]
    lines.append(f"best of the {len(labels)} per sequence: {b['successes']}/{b['rollouts']} ({b['success_rate']:.1f} %)")
    lines += [format_failure_phases(lab, s) for lab, s in result["failure_phases"].items()]
    return "\n".join(lines)


def write_compare(out_dir: Path, name: str, result: dict) -> tuple[Path, Path]:
    """``<out>/<name>.json`` and ``<out>/<name>.txt`` (the table of :func:`format_per_sequence`)."""
    return write_report(out_dir, name, result, format_per_sequence(result))
