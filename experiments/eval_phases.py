"""Where the failed rollouts of a `dexplore-eval` split stop, by the corpus' phase labels.

    python experiments/eval_phases.py RUN/eval/train.csv [MORE.csv ...] [--corpus FOLDER]

Each CSV is a per-sequence table of `dexplore-eval` (`name`, `success`, `frames_played`). A
failed rollout is counted in the phase (approach, close, lift, move, place, release, retreat)
that holds its last played frame; "past lift" counts the rollouts whose last frame lies after
the lift phase (successes included). Phase labels come from each reference's ``meta["phases"]``
(the bundled synthetic corpus has them); a sequence without labels counts as "unlabelled".
Where the CSV has `dexplore-eval`'s ``ended_by`` column, a second line splits each phase's
failures by the limit that ended them.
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("csv", nargs="+", type=Path)
    ap.add_argument("--corpus", default=None, help="corpus folder (default: the bundled one)")
    args = ap.parse_args(argv)
    try:
        corpus = load_corpus(args.corpus)
    except ReferenceError as e:
        sys.exit(f"eval_phases: {e}")
    phases = {r.name: (r.meta.get("phases", {}) if isinstance(r.meta, dict) else {}) for r in corpus.references}
    for path in args.csv:
        try:
            with open(path, newline="") as f:
                rows = list(csv.DictReader(f))
        except OSError as e:
            sys.exit(f"{path}: cannot read it ({e.strerror or e})")
        missing = {"name", "success", "frames_played"} - set(rows[0] if rows else ())
        if missing:
            sys.exit(f"{path}: not a dexplore-eval per-sequence CSV (no column {', '.join(sorted(missing))})")
        try:
            counts, past = phase_counts(rows, phases)
        except (KeyError, ValueError) as e:
            sys.exit(f"{path}: {e.args[0] if e.args else e} (evaluated on another corpus? pass --corpus)")
        print(f"{path}: {len(rows)} rollouts; " + ", ".join(f"{k} {v}" for k, v in counts.items())
              + f"; past the lift {past}")
        if "ended_by" in rows[0]:
            split = ended_by_phase(rows, phases)
            print("  failed, by phase and limit: " + (", ".join(f"{p}/{e} {v}" for (p, e), v in split.items()) or "none"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
