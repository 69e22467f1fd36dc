"""A fresh dexplore-train whose env build refuses an input (here an open user mesh) leaves no
run behind, so the corrected command with the same --run-dir runs instead of being refused as
'already holds a run'; with --overwrite, the previous run stays as it was."""

from __future__ import annotations

from conftest import TINY_TRAIN

from dexplore.cli import train as train_cli
from dexplore.data.corpus import load_corpus
from dexplore.data.reference import save_reference


def test_a_refused_mesh_leaves_the_run_folder_free(tmp_path, capsys):
    (tmp_path / "sheet.obj").write_text("v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0.05 0.05 0.01\nf 1 2 3\nf 2 4 3\n")
    r = load_corpus().get("box_000")
    ref = save_reference(r.replace(name="sheet_seq", object_id="sheet.obj", keypoints=r.keypoints[:30],
                                   joint_rotations=r.joint_rotations[:30], object_pos=r.object_pos[:30],
                                   object_quat=r.object_quat[:30]), tmp_path / "sheet_seq.npz")
    run = tmp_path / "run"
    argv = TINY_TRAIN + ["--references", str(ref), "--world-count", "2", "--iterations", "1", "--no-evaluate",
                         "--run-dir", str(run)]
    assert train_cli.main(argv) == 2
    assert "sheet.obj: the mesh is not watertight" in capsys.readouterr().err
    assert not run.exists()
    assert train_cli.main(argv + ["--object-mesh-repair", "hull"]) == 0
    assert list((run / "checkpoints").glob("*.pt"))
    # --overwrite of that run with the open mesh again: refused at the build, the run kept whole
    before = {p.relative_to(run): p.read_bytes() for p in run.rglob("*") if p.is_file()}
    capsys.readouterr()
    assert train_cli.main(argv + ["--overwrite"]) == 2
    assert "sheet.obj: the mesh is not watertight" in capsys.readouterr().err
    assert {p.relative_to(run): p.read_bytes() for p in run.rglob("*") if p.is_file()} == before
