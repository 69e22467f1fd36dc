"""Sweep expansion, bad sweep files, and result collection."""

import json

import pytest

from dexplore.sweep import SweepError, collect_results, load_sweep, results_markdown, run_sweep


def test_shipped_rse_ablation_expands():
    spec = load_sweep("rse_ablation")
    runs = spec.runs()
    assert len(runs) == 4 * len(spec.seeds)
    names = {r.name for r in runs}
    assert "hand-inspire_rse-false_seed0" in names
    r = next(r for r in runs if r.name == "hand-allegro_rse-false_seed0")
    assert r.args[:2] == ("--preset", "paper")
    assert "--no-rse" in r.args and ("--hand", "allegro") == r.args[r.args.index("--hand") : r.args.index("--hand") + 2]


def test_nested_bool_and_values(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('name="x"\nseeds=[3]\n[grid]\n"ppo.learning_rate"=[0.001]\n"env.prioritized"=[false]\n')
    (run,) = load_sweep(f).runs()
    assert "--ppo.learning-rate" in run.args and "0.001" in run.args
    assert "--env.no-prioritized" in run.args and run.args[-2:] == ("--seed", "3")


@pytest.mark.parametrize(
    "text, match",
    [
        ("name = 'x'\n[grid]\nhand = []\n", "non-empty list"),
        ("seeds = 'a'\n", "seeds"),
        ("bogus = 1\n", "unknown keys"),
        ("name = \n", "cannot read"),
    ],
)
def test_bad_sweep_files(tmp_path, text, match):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(SweepError, match=match) as e:
        load_sweep(f)
    assert str(f) in str(e.value)


def test_unknown_sweep_name():
    with pytest.raises(SweepError, match="not found"):
        load_sweep("no_such_sweep")


def test_collect_and_dry_run(tmp_path, capsys):
    spec = load_sweep("rse_ablation")
    run_sweep(spec, tmp_path, dry_run=True)
    assert capsys.readouterr().out.count("dexplore.cli.train") == len(spec.runs())
    done = spec.runs()[0]
    (tmp_path / done.name / "eval").mkdir(parents=True)
    (tmp_path / done.name / "eval" / "summary.json").write_text(json.dumps({"splits": {"train": {"success_rate": 80.0}}}))
    rows = collect_results(spec, tmp_path)
    assert rows[0]["status"] == "done" and rows[0]["train/success_rate"] == 80.0
    assert all(r["status"] == "missing" for r in rows[1:])
    assert "train/success_rate" in results_markdown(rows)


def test_unfinished_runs_resume_or_start_over(tmp_path, capsys):
    """An interrupted sweep: a run with a checkpoint resumes, one that wrote files but no
    checkpoint starts over (--overwrite), an untouched one starts plainly."""
    spec = load_sweep("rse_ablation")
    resumed, restarted, fresh = spec.runs()[:3]
    (tmp_path / resumed.name / "checkpoints").mkdir(parents=True)
    (tmp_path / resumed.name / "checkpoints" / "latest").write_text("model_000050.pt")
    (tmp_path / restarted.name).mkdir()
    (tmp_path / restarted.name / "metrics.jsonl").write_text("{}\n")
    run_sweep(spec, tmp_path, dry_run=True)
    lines = capsys.readouterr().out.splitlines()
    cmd = {r.name: next(line for line in lines if f"{tmp_path / r.name}" in line.split()) for r in (resumed, restarted, fresh)}
    assert f"--resume {tmp_path / resumed.name}" in cmd[resumed.name] and "--run-dir" not in cmd[resumed.name]
    assert cmd[restarted.name].endswith(f"--run-dir {tmp_path / restarted.name} --overwrite")
    assert cmd[fresh.name].endswith(f"--run-dir {tmp_path / fresh.name}") and "--resume" not in cmd[fresh.name]


def test_cli_options_after_the_name_stay_the_sweeps(tmp_path, capsys):
    """`dexplore-sweep NAME --out DIR --dry-run -- ARGS`: the options after the name are the
    sweep's own, only what follows -- goes to every dexplore-train run."""
    from dexplore.cli import sweep as sweep_cli

    assert sweep_cli.main(["rse_ablation", "--out", str(tmp_path), "--jobs", "2", "--dry-run", "--",
                           "--world-count", "2"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(load_sweep("rse_ablation").runs())
    for line in lines:
        assert "--world-count 2" in line and "--jobs" not in line and "--dry-run" not in line
        assert f"--run-dir {tmp_path / 'rse_ablation'}" in line
    with pytest.raises(SystemExit):
        sweep_cli._main(["rse_ablation", "stray", "--dry-run"])
