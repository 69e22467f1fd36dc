"""A bad flag or choice on a dexplore command is one line, ``PROG: error: ...``, exit status 2,
without argparse's usage block."""

from __future__ import annotations

import importlib

import pytest

CASES = [
    ("dexplore.cli.evaluate", ["run", "--split", "tset"], "dexplore-eval", "invalid choice: 'tset'"),
    ("dexplore.cli.evaluate", ["compare", "a", "--bogus"], "dexplore-eval compare", "unrecognized arguments: --bogus"),
    ("dexplore.cli.retarget", ["--out", "o", "--split", "x"], "dexplore-retarget", "invalid choice: 'x'"),
    ("dexplore.cli.retarget", ["--out", "o", "--huber-delta", "0"], "dexplore-retarget", "--huber-delta > 0 [m], got"),
    ("dexplore.cli.export", ["run", "--format", "tflite"], "dexplore-export", "invalid choice: 'tflite'"),
    ("dexplore.cli.plot", [], "dexplore-plot", "the following arguments are required: run"),
    ("dexplore.cli.info", ["--bogus"], "dexplore-info", "unrecognized arguments: --bogus"),
    ("dexplore.cli.table1", ["--out", "o", "--hands", "shadow"], "dexplore-table1", "invalid choice: 'shadow'"),
    ("dexplore.cli.sweep", [], "dexplore-sweep", "the following arguments are required"),
    ("dexplore.cli.sweep", ["rse_ablation", "--dry-run", "--jobs", "0"], "dexplore-sweep", "--jobs must be >= 1"),
    ("dexplore.cli.view", ["--bogus"], "dexplore-view", "unrecognized arguments: --bogus"),
    ("dexplore.cli.view", ["--corpus", "--port", "-3"], "dexplore-view", "--port must be in 0..65535"),
    ("dexplore.cli.evaluate", ["run", "--max-sequences", "-1"], "dexplore-eval", "--max-sequences must be >= 0"),
]


@pytest.mark.parametrize("module,argv,prog,message", CASES, ids=[f"{c[2]} {' '.join(c[1])}" for c in CASES])
def test_a_bad_flag_is_one_line(module, argv, prog, message, capsys):
    with pytest.raises(SystemExit) as e:
        importlib.import_module(module).main(argv)
    assert e.value.code == 2
    err = [line for line in capsys.readouterr().err.splitlines() if not line.startswith("Warp CUDA warning")]
    assert len(err) == 1 and err[0].startswith(f"{prog}: error: ") and message in err[0], err
    assert err[0].endswith("(--help lists the options)")
