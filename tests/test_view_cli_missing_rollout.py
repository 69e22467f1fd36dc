"""dexplore-view with a rollout file that is not there names the file (one line, exit 2)
instead of looking for a checkpoint under that name."""

from __future__ import annotations

import pytest

from dexplore.cli import view as view_cli


@pytest.mark.parametrize("name", ["rollout.npz", "rollout.usda"])
def test_a_missing_rollout_is_named(tmp_path, capsys, name):
    path = tmp_path / name
    assert view_cli.main([str(path), "--seconds", "0.1", "--port", "0"]) == 2
    err = capsys.readouterr().err
    assert f"dexplore-view: error: {path}: no such file" in err
    assert "checkpoint" not in err and "Traceback" not in err
