"""dexplore-eval --export-references into a folder that already holds robot references refuses
in one line and writes nothing there (the strict tracker would train on the mix)."""

from __future__ import annotations

from conftest import TINY_TRAIN

from dexplore.cli import evaluate as eval_cli
from dexplore.cli import train as train_cli


def test_export_into_a_folder_of_earlier_references_is_refused(tmp_path, capsys):
    run, refs = tmp_path / "run", tmp_path / "refs"
    assert train_cli.main(TINY_TRAIN + ["--world-count", "2", "--iterations", "1", "--no-evaluate",
                                        "--run-dir", str(run)]) == 0
    args = [str(run), "--split", "train", "--max-sequences", "1", "--device", "cpu", "--export-references", str(refs),
            "--export-failed"]  # a one-iteration policy solves nothing
    capsys.readouterr()
    assert eval_cli.main(args) == 0
    said = capsys.readouterr()
    assert "dexplore-eval: train: 1 sequences x 1 rollouts each, 1 worlds\n" in said.out
    assert "dexplore-eval: built 1 worlds in " in said.err  # its own progress lines
    (first,) = refs.glob("*.npz")
    before = first.read_bytes()
    capsys.readouterr()
    assert eval_cli.main(args) == 2
    err = capsys.readouterr().err
    assert f"dexplore-eval: error: --export-references {refs}: already holds an earlier set of robot references (1 file: " in err
    assert [p.name for p in refs.glob("*.npz")] == [first.name] and first.read_bytes() == before
