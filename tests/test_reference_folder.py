"""clear_reference_folder: a folder holding an earlier set of robot references is refused in one
line naming it, or emptied of that set alone with replace=True."""

from __future__ import annotations

import pytest

from dexplore.data.npz_fields import earlier_npz_set
from dexplore.data.robot_reference import RobotReferenceError, clear_reference_folder


def test_earlier_set_refused_or_replaced_and_other_files_kept(tmp_path):
    folder = tmp_path / "refs"
    folder.mkdir()
    for name in ("b.npz", "a.npz", "quality.json", "notes.txt"):
        (folder / name).write_text(name)
    with pytest.raises(RobotReferenceError) as e:
        clear_reference_folder(folder, replace=False, remedy="try another", label="--x ")
    msg = str(e.value)
    assert msg == f"--x {folder}: already holds an earlier set of robot references " \
                  f"(3 files: a.npz, b.npz, quality.json): try another"
    assert sorted(p.name for p in folder.iterdir()) == ["a.npz", "b.npz", "notes.txt", "quality.json"]
    clear_reference_folder(folder, replace=True, remedy="")
    assert [p.name for p in folder.iterdir()] == ["notes.txt"]


def test_missing_or_empty_folder_passes(tmp_path):
    clear_reference_folder(tmp_path / "absent", replace=False, remedy="")
    assert not (tmp_path / "absent").exists()
    clear_reference_folder(tmp_path, replace=False, remedy="")


def test_earlier_npz_set_lists_archives_and_index(tmp_path):
    assert earlier_npz_set(tmp_path / "absent", "index.json") == ([], "")
    assert earlier_npz_set(tmp_path, "index.json") == ([], "")
    for name in ("d.npz", "c.npz", "b.npz", "a.npz", "index.json", "notes.txt"):
        (tmp_path / name).write_text(name)
    files, listing = earlier_npz_set(tmp_path, "index.json")
    assert [f.name for f in files] == ["a.npz", "b.npz", "c.npz", "d.npz", "index.json"]
    assert listing == "5 files: a.npz, b.npz, c.npz, ..."
    files, listing = earlier_npz_set(tmp_path, "quality.json")
    assert listing == "4 files: a.npz, b.npz, c.npz, ..."
