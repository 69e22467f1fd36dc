"""Every command reports a user's input error the same way: return (exit) status 2 and one stderr
line ``PROG: error: MESSAGE``, here for inputs refused before any env is built."""

from __future__ import annotations

import json
import re

import pytest
from conftest import user_error


def _command(module: str):
    """The ``main`` of ``dexplore.cli.<module>``, imported when called (the imports take seconds)."""
    def main(argv):
        import importlib

        return importlib.import_module(f"dexplore.cli.{module}").main(argv)

    return main


_train, _distill, _eval, _plot, _view, _export, _table1 = map(
    _command, ("train", "distill", "evaluate", "plot", "view", "export", "table1"))


def _figure(argv):
    from dexplore.cli.figure import main

    return main(argv)


def _not_scopes(tmp_path):
    """A run folder with a metrics file and a ``scopes.pt`` that is no torch file."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.jsonl").write_text(json.dumps({"iteration": 1, "time_s": 1.0, "success_rate": 0.5}) + "\n")
    (run / "scopes.pt").write_bytes(b"not a torch file")
    return run


# (command, argv given tmp_path, the message's pattern given tmp_path)
CASES = {
    "train-resume-missing": ("dexplore-train", _train, lambda t: ["--resume", str(t / "none")],
                             lambda t: rf"^{re.escape(str(t / 'none' / 'train_config.json'))} not found: not a run folder$"),
    "train-sim-flag": ("dexplore-train", _train, lambda t: ["--preset", "quickstart", "--sim.world-count", "3"],
                       lambda t: r"^--sim.world-count \(use --world-count\): the world takes its world count"),
    "train-device-missing": ("dexplore-train", _train,
                             lambda t: ["--preset", "quickstart", "--device", "cuda:99", "--run-dir", str(t / "new-run")],
                             lambda t: r"^device 'cuda:99': not a device of this machine \(Warp sees: cpu"),
    "train-negative-budget": ("dexplore-train", _train,
                              lambda t: ["--preset", "quickstart", "--time-budget-s", "-5", "--run-dir", str(t / "new-run")],
                              lambda t: r"^--time-budget-s must be > 0 \[s\], got -5.0$"),
    "train-negative-seed": ("dexplore-train", _train,
                            lambda t: ["--preset", "quickstart", "--seed", "-1", "--run-dir", str(t / "new-run")],
                            lambda t: r"seed must be >= 0, got -1$"),
    "train-unknown-hand": ("dexplore-train", _train,
                           lambda t: ["--preset", "quickstart", "--hand", "nosuchhand", "--run-dir", str(t / "new-run")],
                           lambda t: r"^unknown hand 'nosuchhand': not a bundled hand"),
    "train-negative-eval-sequences": ("dexplore-train", _train,
                                      lambda t: ["--preset", "quickstart", "--eval-max-sequences", "-1",
                                                 "--run-dir", str(t / "new-run")],
                                      lambda t: r"^--iterations, --max-sequences and --eval-max-sequences must be >= 0$"),
    "figure-unknown-sequence": ("python -m dexplore.cli.figure", _figure,
                                lambda t: [str(t / "f.png"), "--sequence", "nosuch_000"],
                                lambda t: r"^--sequence nosuch_000: no such sequence in the bundled corpus "),
    "figure-no-steps": ("python -m dexplore.cli.figure", _figure, lambda t: [str(t / "f.png"), "--steps", "0"],
                        lambda t: r"^--steps must be >= 1, --distance > 0 and --port in 0..65535, got 0, 0.28 and 8097"),
    "figure-missing-folder": ("python -m dexplore.cli.figure", _figure, lambda t: [str(t / "absent" / "f.png")],
                              lambda t: rf"^{re.escape(str(t / 'absent' / 'f.png'))}: its folder .* does not exist"),
    "distill-resume-missing": ("dexplore-distill", _distill, lambda t: ["--resume", str(t / "none")],
                               lambda t: rf"^{re.escape(str(t / 'none' / 'distill_config.json'))} not found: not a "
                                         rf"dexplore-distill run folder$"),
    "distill-negative-eval-sequences": ("dexplore-distill", _distill,
                                        lambda t: ["--teacher", str(t), "--eval-max-sequences", "-1"],
                                        lambda t: r"^--eval-max-sequences must be >= 0 \(0: all\), got -1$"),
    "distill-teacher-missing": ("dexplore-distill", _distill, lambda t: ["--teacher", str(t / "none")],
                                lambda t: rf"^--teacher {re.escape(str(t / 'none'))}: no such run folder or checkpoint$"),
    "eval-missing-run": ("dexplore-eval", _eval, lambda t: [str(t / "none"), "--device", "cpu"],
                         lambda t: rf"^no checkpoint found at {re.escape(str(t / 'none'))}$"),
    "eval-train-replay-missing-run": ("dexplore-eval train-replay", _eval,
                                      lambda t: ["train-replay", str(t / "none"), "--device", "cpu"],
                                      lambda t: rf"^no checkpoint found at {re.escape(str(t / 'none'))}$"),
    "eval-envelopes-no-scopes": ("dexplore-eval envelopes", _eval, lambda t: ["envelopes", str(t)],
                                 lambda t: rf"^{re.escape(str(t))}: no checkpoint holding a scope state and no scopes.pt$"),
    "plot-not-a-scope-state": ("dexplore-plot", _plot, lambda t: [str(_not_scopes(t)), "--out", str(t / "plots")],
                               lambda t: rf"^{re.escape(str(t / 'run' / 'scopes.pt'))}: not a readable scope state"),
    "plot-no-metrics": ("dexplore-plot", _plot, lambda t: [str(t)],
                        lambda t: rf"^{re.escape(str(t / 'metrics.jsonl'))}: no metrics.jsonl \(or .gz\)"),
    "view-unknown-sequence": ("dexplore-view", _view, lambda t: ["--corpus", "--no-hand", "--sequences", "no_such_seq"],
                              lambda t: r"^no sequence \['no_such_seq'\] in the corpus \(has \["),
    "view-missing-run": ("dexplore-view", _view, lambda t: [str(t / "none"), "--device", "cpu"],
                         lambda t: rf"^no checkpoint found at {re.escape(str(t / 'none'))}$"),
    "export-missing-run": ("dexplore-export", _export, lambda t: [str(t / "none"), "--out", str(t / "out")],
                           lambda t: rf"^no checkpoint found at {re.escape(str(t / 'none'))}$"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_user_error_is_status_2_and_one_line(case, tmp_path, capsys):
    prog, main, argv, pattern = CASES[case]
    args = argv(tmp_path)
    capsys.readouterr()
    try:
        status = main(args)
    except SystemExit as e:  # an option refused by the command's argument parser
        status = e.code
    assert status == 2
    msg = user_error(capsys.readouterr().err, prog)
    assert re.search(pattern(tmp_path), msg), msg
    assert not (tmp_path / "f.png").exists()
    assert not (tmp_path / "plots").exists() and not (tmp_path / "out").exists() and not (tmp_path / "new-run").exists()


def test_table1_passes_on_a_failed_row_commands_status(tmp_path, capsys):
    """A row's command that refuses its input (here dexplore-train, a missing corpus) says why in
    its own line; dexplore-table1 then names the row in one line of its own and exits with that
    command's status, 2."""
    capsys.readouterr()
    assert _table1(["--out", str(tmp_path / "t"), "--toy", "--hands", "inspire", "--corpus", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err
    assert str(tmp_path / "none") in user_error(err, "dexplore-train")
    assert user_error(err, "dexplore-table1") == "inspire dexplore: dexplore-train failed (exit status 2)"
    assert not (tmp_path / "t" / "runs").exists() and not list((tmp_path / "t" / "rows").iterdir())


def test_table1_refuses_bad_train_flags_and_row_files_before_any_row_runs(tmp_path, capsys):
    out = tmp_path / "t"
    capsys.readouterr()
    assert _table1(["--out", str(out), "--toy", "--hands", "inspire", "--", "--no-such-flag", "1"]) == 2
    err = capsys.readouterr().err
    assert "the dexplore-train flags after --, --no-such-flag 1: refused" in err.splitlines()[-1]
    assert not out.exists()
    (out / "rows").mkdir(parents=True)
    (out / "rows" / "inspire-dexplore.json").write_text("{not json")
    assert _table1(["--out", str(out), "--toy", "--hands", "inspire"]) == 2
    msg = user_error(capsys.readouterr().err, "dexplore-table1")
    assert msg.startswith(f"{out / 'rows' / 'inspire-dexplore.json'}: not a dexplore-table1 row record (JSONDecodeError")
    assert not (out / "runs").exists()
