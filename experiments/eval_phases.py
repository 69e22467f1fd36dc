"""Where the failed rollouts of a `dexplore-eval` split stop, by the corpus' phase labels.

    python experiments/eval_phases.py RUN/eval/train.csv [MORE.csv ...] [--corpus FOLDER]
    python experiments/eval_phases.py A.csv B.csv ... --per-sequence [--labels A B ...]

Each CSV is a per-sequence table of `dexplore-eval` (`name`, `success`, `frames_played`). A
failed rollout is counted in the phase (approach, close, lift, move, place, release, retreat)
that holds its last played frame; "past lift" counts the rollouts whose last frame lies after
the lift phase (successes included). Phase labels come from each reference's ``meta["phases"]``
(the bundled synthetic corpus has them); a sequence without labels counts as "unlabelled".
Where the CSV has `dexplore-eval`'s ``ended_by`` column, a second line splits each phase's
failures by the limit that ended them.

``--per-sequence`` compares policies instead: one row per sequence, one column per CSV, each
cell the successes over the rollouts of that sequence (4 for a `--repeats 4` evaluation) and,
where some failed, the phase most of its failures stop in. A last line gives the best CSV per
sequence pooled ("best of"): what a policy that did as well as the best one on every sequence
would reach. Columns are labelled by ``--labels`` or else by each CSV's folder name.
"""

from __future__ import annotations

import argparse
import collections
import csv
import sys
from pathlib import Path

from dexplore.data.corpus import load_corpus
from dexplore.data.reference import ReferenceError
from dexplore.data.synthetic.motion import PHASES

# The train sequences that sessions 10-20's per-sequence analyses group by object (the
# results' hand_tracking.py and scope_envelopes.py): where RSE and w/o RSE differed most.
OBJECT_GROUPS = {"plates": ("plate_000", "plate_001", "plate_002"),
                 "tubes and bottles": ("toothpaste_001", "toothpaste_002", "bottle_000", "bottle_002"),
                 "cups": ("cup_000", "cup_001", "cup_002")}


def phase_of(row: dict, phases: dict[str, dict]) -> str:
    """The phase holding a rollout's last played frame, "success", or "unlabelled"."""
    name, last = row["name"], int(row["frames_played"]) - 1
    if name not in phases:
        raise KeyError(f"sequence {name!r} is not in the corpus")
    if row["success"] == "True":
        return "success"
    if not phases[name]:
        return "unlabelled"
    return next((p for p, (a, b) in phases[name].items() if a <= last <= b), "after the last phase")


def ended_by_phase(rows: list[dict], phases: dict[str, dict]) -> dict[tuple[str, str], int]:
    """(phase, ended_by) -> count over the failed rollouts, most frequent first."""
    count = collections.Counter((phase_of(r, phases), r["ended_by"]) for r in rows if r["success"] != "True")
    return dict(count.most_common())


def phase_counts(rows: list[dict], phases: dict[str, dict]) -> tuple[dict[str, int], int]:
    """(count per phase or "success", number of rollouts carried past the lift)."""
    count: collections.Counter = collections.Counter()
    past_lift = 0
    for r in rows:
        where, ph, last = phase_of(r, phases), phases[r["name"]], int(r["frames_played"]) - 1
        count[where] += 1
        if "lift" in ph and last > ph["lift"][1]:
            past_lift += 1
    order = ["success", *PHASES, "after the last phase", "unlabelled"]
    return {k: count[k] for k in order if count[k]}, past_lift


def per_sequence(tables: dict[str, list[dict]], phases: dict[str, dict]) -> dict[str, dict[str, tuple[int, int, str]]]:
    """sequence -> label -> (successes, rollouts, the phase most of its failures stop in, or "").
    Sequences in the order first met; a sequence missing from a table has no entry for it."""
    out: dict[str, dict[str, tuple[int, int, str]]] = {}
    for label, rows in tables.items():
        by_seq: dict[str, list[dict]] = {}
        for r in rows:
            by_seq.setdefault(r["name"], []).append(r)
        for name, rs in by_seq.items():
            fails = collections.Counter(phase_of(r, phases) for r in rs if r["success"] != "True")
            top = fails.most_common(1)[0][0] if fails else ""
            out.setdefault(name, {})[label] = (sum(r["success"] == "True" for r in rs), len(rs), top)
    return out


def best_of(table: dict[str, dict[str, tuple[int, int, str]]]) -> tuple[int, int]:
    """(successes, rollouts) pooled over the sequences, each at its best table's success rate."""
    won = total = 0
    for cells in table.values():
        ok, n, _ = max(cells.values(), key=lambda c: c[0] / c[1])
        won, total = won + ok, total + n
    return won, total


def _read_rows(path: Path, phases: dict[str, dict]) -> list[dict]:
    """The rows of a dexplore-eval per-sequence CSV; a missing file, a missing column or a
    sequence the corpus lacks ends the command with one line naming the file."""
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as e:
        sys.exit(f"{path}: cannot read it ({e.strerror or e})")
    missing = {"name", "success", "frames_played"} - set(rows[0] if rows else ())
    if missing:
        sys.exit(f"{path}: not a dexplore-eval per-sequence CSV (no column {', '.join(sorted(missing))})")
    unknown = sorted({r["name"] for r in rows} - set(phases))
    if unknown:
        sys.exit(f"{path}: sequence {unknown[0]!r} is not in the corpus (evaluated on another corpus? pass --corpus)")
    for i, r in enumerate(rows, start=2):  # line 1 is the header
        if not (r["frames_played"] or "").isdigit():
            sys.exit(f"{path}:{i}: frames_played must be a whole number, got {r['frames_played']!r}")
    return rows


def _print_per_sequence(paths: list[Path], labels: list[str] | None, phases: dict[str, dict]) -> None:
    labels = labels or [p.parent.name or str(p) for p in paths]
    if len(labels) != len(paths):
        sys.exit(f"eval_phases: {len(labels)} labels for {len(paths)} CSVs")
    if len(set(labels)) != len(labels):
        sys.exit(f"eval_phases: column labels must differ (got {labels}); pass --labels")
    tables = {lab: _read_rows(p, phases) for lab, p in zip(labels, paths)}
    table = per_sequence(tables, phases)
    w = max(16, *(len(lab) + 2 for lab in labels))
    print(f"{'sequence':<18}" + "".join(f"{lab:>{w}}" for lab in labels))
    def cell(c: tuple[int, int, str] | None) -> str:
        if c is None:
            return "-"
        ok, n, stop = c
        return f"{ok}/{n} {stop}".rstrip()

    for name, cells in table.items():
        print(f"{name:<18}" + "".join(f"{cell(cells.get(lab)):>{w}}" for lab in labels))
    totals = [(sum(c[lab][0] for c in table.values() if lab in c), sum(c[lab][1] for c in table.values() if lab in c))
              for lab in labels]
    print(f"{'all':<18}" + "".join(f"{f'{ok}/{n} ({100 * ok / n:.1f} %)':>{w}}" for ok, n in totals))
    won, total = best_of(table)
    print(f"best of the {len(labels)} per sequence: {won}/{total} ({100 * won / total:.1f} %)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("csv", nargs="+", type=Path)
    ap.add_argument("--corpus", default=None, help="corpus folder (default: the bundled one)")
    ap.add_argument("--per-sequence", action="store_true",
                    help="one row per sequence, one column per CSV (successes / rollouts, and where failures stop)")
    ap.add_argument("--labels", nargs="+", default=None, help="column labels for --per-sequence (default: folder names)")
    args = ap.parse_args(argv)
    try:
        corpus = load_corpus(args.corpus)
    except ReferenceError as e:
        sys.exit(f"eval_phases: {e}")
    phases = {r.name: (r.meta.get("phases", {}) if isinstance(r.meta, dict) else {}) for r in corpus.references}
    if args.per_sequence:
        _print_per_sequence(args.csv, args.labels, phases)
        return 0
    for path in args.csv:
        rows = _read_rows(path, phases)
        counts, past = phase_counts(rows, phases)
        print(f"{path}: {len(rows)} rollouts; " + ", ".join(f"{k} {v}" for k, v in counts.items())
              + f"; past the lift {past}")
        if "ended_by" in rows[0]:
            split = ended_by_phase(rows, phases)
            print("  failed, by phase and limit: " + (", ".join(f"{p}/{e} {v}" for (p, e), v in split.items()) or "none"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
