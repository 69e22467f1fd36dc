"""The Ray backend of dexplore-sweep: two real trials on a local Ray instance give the same
runs and the same results table as the local backend."""

import json
import sys

import pytest

from conftest import TINY_TRAIN
from dexplore.sweep import SweepError, collect_results, load_sweep, results_markdown, run_sweep

ray = pytest.importorskip("ray")


def _spec(tmp_path):
    f = tmp_path / "two.toml"
    args = TINY_TRAIN + ["--iterations", "1", "--device", "cpu"]
    f.write_text('name = "two"\nseeds = [0, 1]\nargs = ' + json.dumps(args) + "\n")
    return load_sweep(f)


def test_two_trials_on_local_ray_match_the_local_backend(tmp_path, capsys):
    from dexplore.sweep.ray_backend import run_sweep_ray

    spec = _spec(tmp_path)
    ray.init(num_cpus=2, num_gpus=0, include_dashboard=False, log_to_driver=False)
    try:
        outcomes = run_sweep_ray(spec, tmp_path / "ray", cpus_per_trial=1)
        assert sorted(o.run.name for o in outcomes) == ["seed0", "seed1"]
        assert all(o.returncode == 0 and not o.skipped for o in outcomes), capsys.readouterr().out
        printed = capsys.readouterr().out
        assert printed.count("[sweep] seed") == 2 and "FAILED" not in printed
        again = run_sweep_ray(spec, tmp_path / "ray")  # finished trials are not run again
        assert [o.skipped for o in again] == [True, True]
    finally:
        ray.shutdown()
    run_sweep(spec, tmp_path / "local", jobs=1)
    by_ray, local = collect_results(spec, tmp_path / "ray"), collect_results(spec, tmp_path / "local")
    assert [r["status"] for r in by_ray] == ["done", "done"]
    assert "train/success_rate" in by_ray[0]
    assert results_markdown(by_ray) == results_markdown(local)


def test_ray_dry_run_prints_the_local_commands(tmp_path, capsys):
    from dexplore.sweep.ray_backend import run_sweep_ray

    spec = _spec(tmp_path)
    run_sweep_ray(spec, tmp_path / "o", gpus_per_trial=1, dry_run=True)
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and all(line.endswith("--device cuda:0") and "dexplore.cli.train" in line for line in lines)
    assert not ray.is_initialized()


def test_ray_option_errors(tmp_path, monkeypatch, capsys):
    from dexplore.cli import sweep as sweep_cli
    from dexplore.sweep.ray_backend import run_sweep_ray

    spec = _spec(tmp_path)
    with pytest.raises(SweepError, match="cpus-per-trial"):
        run_sweep_ray(spec, tmp_path / "o", cpus_per_trial=0)
    with pytest.raises(SystemExit):
        sweep_cli._main(["rse_ablation", "--backend", "ray", "--jobs", "2", "--dry-run"])
    assert "belong to the local backend" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        sweep_cli._main(["rse_ablation", "--gpus-per-trial", "1", "--dry-run"])
    assert "need --backend ray" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "ray", None)  # as on an install without the ray extra
    with pytest.raises(SweepError, match=r"pip install 'dexplore\[ray\]'"):
        run_sweep_ray(spec, tmp_path / "o")
    assert not (tmp_path / "o").exists()
