"""clear_reference_folder: a folder holding an earlier set of robot references is refused in one
line naming it, or emptied of that set alone with replace=True."""

from __future__ import annotations

import pytest

from dexplore.data.robot_reference import RobotReferenceError, clear_reference_folder


def test_earlier_set_refused_or_replaced_and_other_files_kept(tmp_path):
    folder = tmp_path / "refs"
    folder.mkdir()
    for name in ("b.npz", "a.npz", "quality.json", "notes.txt"):
        (folder / name).write_text(name)
    with pytest.raises(RobotReferenceError) as e:
        clear_reference_folder(folder, replace=False, remedy="try another", label="--x ")
    msg = str(e.value)
    assert msg == f"--x {folder}: already holds 3 file(s) of an earlier set of robot references " \
                  f"(a.npz, b.npz, quality.json): try another"
    assert sorted(p.name for p in folder.iterdir()) == ["a.npz", "b.npz", "notes.txt", "quality.json"]
    clear_reference_folder(folder, replace=True, remedy="")
    assert [p.name for p in folder.iterdir()] == ["notes.txt"]


def test_missing_or_empty_folder_passes(tmp_path):
    clear_reference_folder(tmp_path / "absent", replace=False, remedy="")
    assert not (tmp_path / "absent").exists()
    clear_reference_folder(tmp_path, replace=False, remedy="")
