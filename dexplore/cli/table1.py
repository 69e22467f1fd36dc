"""``dexplore-table1``: the paper's Table 1, eight rows (four methods x Inspire, Allegro), one command.

    dexplore-table1 --out table1-2026-12-20-h100 --budget-s 1800        # GPU: 30 min of training a row
    dexplore-table1 --out toy --toy                                      # CPU: every row at toy size

Per hand, the rows run in the order their inputs need: Dexplore (RSE), Dexplore w/o RSE, DexTrack
w/ AnyTeleop (``dexplore-retarget`` of the corpus, then the strict tracker on it) and DexTrack w/ Ours
(the Dexplore run's successful evaluation rollouts exported as robot references, then the strict
tracker on them: a sequence Dexplore did not solve gives the tracker nothing to track, so the row's
success counts it as failed, and its Split cell says how many sequences had a reference; with no
train-split reference at all the row is recorded at 0 % without training). The toy preset exports
the failed rollouts too, since a one-iteration policy solves nothing. Every training gets the same
``--budget-s`` of wall time (``dexplore-train --time-budget-s``) and is evaluated by
dexplore-train's own evaluation (train and test splits). A finished row is written to
``<out>/rows/<hand>-<row>.json`` (its metrics, card, budget, commit, run folder) and skipped when
the command runs again, so an interrupted table resumes row by row (an unfinished row starts
again). ``<out>/table1.md`` is rewritten after every row: ours beside the paper's figures.
Flags after ``--`` go to every ``dexplore-train`` call (e.g. ``-- --world-count 8192``).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from .errors import CliParser

__all__ = ["main", "ROWS", "PAPER", "table_markdown"]

ROWS = ("dextrack-anyteleop", "dextrack-ours", "norse", "dexplore")
"""Table order."""
LABELS = {"dextrack-anyteleop": "DexTrack w/ AnyTeleop (strict tracker)", "dextrack-ours": "DexTrack w/ Ours (strict tracker)",
          "norse": "Dexplore (w/o RSE)", "dexplore": "Dexplore"}
RUN_ORDER = ("dexplore", "norse", "dextrack-anyteleop", "dextrack-ours")
"""The order rows run in: w/ Ours plays the Dexplore run's rollouts."""
HANDS = ("inspire", "allegro")
PAPER = {  # Table 1 of the paper: R_err [rad], T_err [cm], E_finger [cm] (successful / all frames), success [%]
    ("inspire", "dextrack-anyteleop"): ("0.475 / 0.216", "4.93 / 2.29", "6.71 / 5.67", "7.4"),
    ("inspire", "dextrack-ours"): ("0.515 / 0.467", "3.75 / 3.26", "6.43 / 6.28", "69.8"),
    ("inspire", "norse"): ("0.514 / 0.333", "3.88 / 2.59", "6.12 / 5.71", "29.9"),
    ("inspire", "dexplore"): ("0.474 / 0.452", "3.77 / 3.65", "6.06 / 6.04", "87.7"),
    ("allegro", "dextrack-anyteleop"): ("0.595 / 0.471", "4.21 / 3.39", "9.38 / 9.36", "45.9"),
    ("allegro", "dextrack-ours"): ("0.560 / 0.512", "4.79 / 4.32", "8.00 / 7.91", "77.4"),
    ("allegro", "norse"): ("0.549 / 0.481", "4.19 / 3.68", "7.98 / 7.92", "29.9"),
    ("allegro", "dexplore"): ("0.494 / 0.454", "4.48 / 4.06", "8.10 / 8.01", "78.7"),
}
TOY_TRAIN = ["--preset", "quickstart", "--world-count", "4", "--max-sequences", "2", "--eval-max-sequences", "1",
             "--eval-splits", "train", "--runner.no-progress-bar", "--ppo.num-steps-per-env", "8", "--iterations", "1"]
"""The CPU toy preset: a training of one PPO iteration on two sequences, evaluated on one."""
TOY_RETARGET = ["--split", "train", "--max-sequences", "2", "--max-frames", "10"]
TOY_EXPORT = ["--split", "train", "--max-sequences", "1", "--export-failed"]


NO_ROLLOUTS = {k: float("nan") for k in ("R_err_success", "R_err_all", "T_err_success", "T_err_all",
                                         "E_finger_success", "E_finger_all")} | {"success_rate": 0.0}
"""A split a row has no rollout of (w/ Ours where Dexplore solved none of its sequences)."""


def _over_split(rate: float, covered: list[int]) -> float:
    """A w/ Ours success rate [%] over its tracked sequences as a rate over every sequence of the
    split, ``covered`` = [sequences with a reference, sequences]: the others count as failed."""
    k, n = covered
    return rate * k / n if k and n else 0.0


def _fmt(v: float, digits: int) -> str:
    return "-" if v != v else f"{v:.{digits}f}"


def _budget(record: dict) -> str:
    """The Budget cell: the wall-time cap; a toy row (one PPO iteration) says so, since it ends
    long before its cap."""
    return f"{record['budget_s']:g}" + (" (toy: 1 iteration)" if record.get("toy") else "")


def table_markdown(rows: dict[tuple[str, str], dict], hands=HANDS) -> str:
    """Table 1 as markdown: per hand, method and split, ours and (below it) the paper's figures."""
    head = ("| Embodiment | Method | Split | R_err (rad) | T_err (cm) | E_finger (cm) | Success (%) | Card | Budget (s) | "
            "Commit |\n|---|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for hand in hands:
        for row in ROWS:
            r = rows.get((hand, row))
            label = LABELS[row]
            if r is None:
                lines.append(f"| {hand} | {label} | - | not run | | | | | | |")
            else:
                commit = (r.get("commit") or {}).get("commit", "?")[:10] + ("+dirty" if (r.get("commit") or {}).get("dirty") else "")
                coverage = r.get("coverage") or {}
                for split in list(r["splits"]) + [s for s in coverage if s not in r["splits"]]:
                    o = r["splits"].get(split, NO_ROLLOUTS)
                    cell, rate = split, o["success_rate"]
                    if split in coverage:  # w/ Ours: the sequences without a Dexplore reference count as failed
                        k, n = coverage[split]
                        cell, rate = f"{split} ({k} of {n} with a reference)", _over_split(rate, coverage[split])
                    lines.append(f"| {hand} | {label} | {cell} | {_fmt(o['R_err_success'], 3)} / {_fmt(o['R_err_all'], 3)} | "
                                 f"{_fmt(o['T_err_success'], 2)} / {_fmt(o['T_err_all'], 2)} | "
                                 f"{_fmt(o['E_finger_success'], 2)} / {_fmt(o['E_finger_all'], 2)} | "
                                 f"{rate:.1f} | {r['card']} | {_budget(r)} | {commit} |")
            p = PAPER[(hand, row)]
            lines.append(f"| {hand} | {label} | paper (GRAB) | {p[0]} | {p[1]} | {p[2]} | {p[3]} | IsaacGym | - | - |")
    return "\n".join(lines) + ("\n\nErrors over successful rollouts / over all frames. The paper trains on GRAB; "
                               "ours on the corpus named in each row's JSON (rows/).\n")


class StepFailed(Exception):
    """A command a row runs (dexplore-train, -retarget, -eval) returned ``status`` != 0; it has
    said why on stderr already."""

    def __init__(self, what: str, status: int):
        super().__init__(f"{what} failed (exit status {status})")
        self.status = status


def main(argv: list[str] | None = None) -> int:
    """Exit status 0, 2 for a user error of its own, or a failed row command's own status (2: that
    command's user error, which it named on the line before)."""
    import sys

    from .errors import run_cli

    def go() -> int:
        try:
            return _main(argv)
        except StepFailed as e:
            print(f"dexplore-table1: error: {e}", file=sys.stderr)
            return e.status

    return run_cli("dexplore-table1", go)


def _main(argv: list[str] | None) -> int:
    import sys

    argv = sys.argv[1:] if argv is None else list(argv)
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    own = argv[:argv.index("--")] if "--" in argv else argv
    p = CliParser(prog="dexplore-table1", description=(__doc__ or "").splitlines()[0])
    p.add_argument("--out", type=Path, required=True, help="output folder (runs/, refs/, rows/, table1.md)")
    p.add_argument("--hands", nargs="+", default=list(HANDS), choices=list(HANDS))
    p.add_argument("--budget-s", type=float, default=1800.0, help="training wall time of every row [s]")
    p.add_argument("--corpus", default=None, help="human corpus folder (default: the bundled one)")
    p.add_argument("--toy", action="store_true", help="the CPU toy preset: every row at toy size")
    a = p.parse_args(own)
    if a.budget_s <= 0:
        p.error(f"--budget-s must be > 0, got {a.budget_s}")
    out = a.out
    if extra:  # checked before any row runs, not when the first dexplore-train reads them
        from . import train as train_cli

        try:
            train_cli.parse_args(extra)
        except SystemExit as e:
            if e.code:
                from dexplore.learn.errors import LearnConfigError

                raise LearnConfigError(f"the dexplore-train flags after --, {' '.join(extra)}: refused "
                                       f"(dexplore-train's message above)") from None
            raise
    rows = _load_rows(out)
    (out / "rows").mkdir(parents=True, exist_ok=True)
    for hand in a.hands:
        for row in RUN_ORDER:
            done = out / "rows" / f"{hand}-{row}.json"
            if done.is_file():
                print(f"dexplore-table1: {hand} {row}: done ({done}), skipping", flush=True)
                continue
            t0 = time.time()
            run, coverage = _run_row(out, hand, row, a, extra)
            if run is None:  # w/ Ours with no train-split reference: nothing to train on
                print(f"dexplore-table1: {hand} {row}: the Dexplore run solved no train sequence, so the tracker has "
                      f"no reference to train on; recorded at 0 % (a longer --budget-s trains Dexplore further)",
                      flush=True)
                summary, prov = {"splits": {}}, json.loads((out / "runs" / f"{hand}-dexplore" / "provenance.json").read_text())
            else:
                summary = json.loads((run / "eval" / "summary.json").read_text())
                prov = json.loads((run / "provenance.json").read_text())
            record = {"hand": hand, "row": row, "label": LABELS[row], "budget_s": a.budget_s,
                      "card": prov.get("device_name"), "device": prov.get("device"), "commit": prov.get("source"),
                      "run_dir": str(run) if run else None, "corpus_sequences": prov.get("corpus_sequences"),
                      "splits": summary["splits"], "wall_s": time.time() - t0, "toy": a.toy}
            if coverage is not None:
                record["coverage"] = coverage
            done.write_text(json.dumps(record, indent=1))
            rows[(hand, row)] = record
            (out / "table1.md").write_text(table_markdown(rows))
            rates = {s: o["success_rate"] for s, o in summary["splits"].items()}
            if coverage is not None:  # over every sequence of the split, as in the table
                rates = {s: _over_split(rates.get(s, 0.0), covered) for s, covered in coverage.items()}
            print(f"dexplore-table1: {hand} {row}: {json.dumps(rates)} % success ({time.time() - t0:.0f} s)", flush=True)
    (out / "table1.md").write_text(table_markdown(rows))
    print(f"dexplore-table1: wrote {out / 'table1.md'}", flush=True)
    return 0


def _load_rows(out: Path) -> dict:
    """The rows an earlier run of the command finished, ``{(hand, row): record}``; a file there that
    is no row record is an EvalInputError naming it."""
    from dexplore.eval.errors import EvalInputError

    rows = {}
    for f in sorted((out / "rows").glob("*.json")):
        try:
            r = json.loads(f.read_text())
            rows[(r["hand"], r["row"])] = r
        except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError) as e:
            raise EvalInputError(f"{f}: not a dexplore-table1 row record ({type(e).__name__}: {e}); "
                                 f"remove it to run that row again") from None
    return rows


def _check(rc: int, what: str) -> None:
    if rc != 0:
        raise StepFailed(what, rc)


def _run_row(out: Path, hand: str, row: str, a, extra: list[str]) -> tuple[Path | None, dict | None]:
    """Train (and evaluate) one row. Returns its run folder (None: w/ Ours had no train-split
    reference to train on) and, for w/ Ours, ``{split: [sequences with a reference, sequences]}``."""
    from dexplore.data.robot_reference import clear_reference_folder

    from . import evaluate as eval_cli
    from . import retarget as retarget_cli
    from . import train as train_cli

    run = out / "runs" / f"{hand}-{row}"
    train = (TOY_TRAIN if a.toy else ["--iterations", "100000000"]) + [
        "--hand", hand, "--time-budget-s", f"{a.budget_s:g}", "--run-dir", str(run), "--overwrite"]
    corpus = ["--corpus", str(a.corpus)] if a.corpus else []
    coverage = None
    if row == "dexplore":
        argv = train + corpus
    elif row == "norse":
        argv = train + corpus + ["--no-rse"]
    elif row == "dextrack-anyteleop":
        refs = out / "refs" / f"{hand}-anyteleop"
        _check(retarget_cli.main(["--hand", hand, "--out", str(refs), "--overwrite"] + corpus + (TOY_RETARGET if a.toy else [])),
               f"{hand}: dexplore-retarget")
        argv = train + ["--task", "strict", "--corpus", str(refs)]
    else:
        refs = out / "refs" / f"{hand}-ours"
        source = out / "runs" / f"{hand}-dexplore"
        export = out / "runs" / f"{hand}-export"
        clear_reference_folder(refs, replace=True, remedy="")  # an unfinished earlier try of this row: export afresh
        _check(eval_cli.main([str(source), "--export-references", str(refs), "--out", str(export)]
                             + corpus + (TOY_EXPORT if a.toy else ["--split", "train", "test"])),
               f"{hand}: dexplore-eval --export-references")
        coverage = _coverage(refs, export)
        if not coverage.get("train", [0, 0])[0]:
            return None, coverage
        argv = train + ["--task", "strict", "--corpus", str(refs)]
    _check(train_cli.main(argv + extra), f"{hand} {row}: dexplore-train")
    return run, coverage


def _coverage(refs: Path, export: Path) -> dict[str, list[int]]:
    """Per split the export evaluated: [its sequences that have an exported reference, its
    sequences] (``export/eval/summary.json`` counts them)."""
    from dexplore.data.robot_reference import load_robot_references

    evaluated = json.loads((export / "eval" / "summary.json").read_text())["splits"]
    have: dict[str, set] = {}
    for r in (load_robot_references(refs) if any(refs.glob("*.npz")) else ()):
        if not r.meta.get("repeat"):
            have.setdefault(r.meta.get("split"), set()).add(r.name)
    return {split: [len(have.get(split, ())), int(o["sequences"])] for split, o in evaluated.items()}


if __name__ == "__main__":
    raise SystemExit(main())
