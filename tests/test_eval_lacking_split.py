"""dexplore-eval of only splits the corpus lacks is a one-line error that leaves the run's
earlier evaluation (eval/summary.json, table1.md) as it was, instead of replacing it by empty
tables."""

from __future__ import annotations

from conftest import TINY_TRAIN

from dexplore.cli import evaluate as eval_cli
from dexplore.cli import train as train_cli


def test_eval_of_a_lacking_split_keeps_the_earlier_tables(tmp_path, capsys):
    run = tmp_path / "run"
    assert train_cli.main(TINY_TRAIN + ["--world-count", "2", "--iterations", "1", "--run-dir", str(run)]) == 0
    summary, table = (run / "eval" / "summary.json").read_text(), (run / "eval" / "table1.md").read_text()
    assert '"train"' in summary
    capsys.readouterr()
    # the bundled corpus has no unseen_objects split
    assert eval_cli.main([str(run), "--split", "unseen_objects", "--device", "cpu"]) == 2
    err = capsys.readouterr().err
    assert "dexplore-eval: error: the bundled corpus: no sequences in split(s) unseen_objects" in err
    assert (run / "eval" / "summary.json").read_text() == summary
    assert (run / "eval" / "table1.md").read_text() == table
