"""`dexplore-sweep NAME --dry-run` prints the commands and creates no folder, in either backend."""

from __future__ import annotations

import pytest

from dexplore.cli import sweep as sweep_cli


@pytest.mark.parametrize("backend", ["local", "ray"])
def test_dry_run_creates_no_folder(tmp_path, capsys, backend):
    out = tmp_path / "sweeps"
    assert sweep_cli.main(["rse_ablation", "--out", str(out), "--backend", backend, "--dry-run"]) == 0
    assert capsys.readouterr().out.count("dexplore.cli.train") == 4
    assert not out.exists()
