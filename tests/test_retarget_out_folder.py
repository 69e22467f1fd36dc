"""dexplore-retarget into a folder that already holds robot references refuses in one line
(the strict tracker trains on every *.npz there, so a second run would mix with the first);
--overwrite replaces them."""

from __future__ import annotations

from dexplore.cli.retarget import main
from dexplore.data.robot_reference import load_robot_reference


def test_second_retargeting_into_a_folder_refuses_or_overwrites(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["--hand", "inspire", "--out", str(out), "--max-sequences", "2", "--max-frames", "3"]) == 0
    first = sorted(f.name for f in out.glob("*.npz"))
    assert len(first) == 2
    capsys.readouterr()
    assert main(["--hand", "inspire", "--out", str(out), "--max-sequences", "1", "--max-frames", "4"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"dexplore-retarget: error: {out}: already holds an earlier set of robot references (3 files: "), err
    assert "--overwrite" in err[0]
    assert sorted(f.name for f in out.glob("*.npz")) == first  # nothing touched
    assert main(["--hand", "inspire", "--out", str(out), "--max-sequences", "1", "--max-frames", "4",
                 "--overwrite"]) == 0
    (only,) = sorted(out.glob("*.npz"))
    assert only.name == first[0] and load_robot_reference(only).num_frames == 4
