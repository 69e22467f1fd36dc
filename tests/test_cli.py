"""The CLIs: --help of each, every preset constructs, a tiny CPU training run (train,
checkpoint, evaluate), its resume, evaluation and plots; the corpus/hand summary."""

from __future__ import annotations

import gzip
import json
import re
import shutil
import subprocess
import sys

import pytest
import torch

from dexplore.cli import evaluate as eval_cli
from dexplore.cli import info as info_cli
from dexplore.cli import plot as plot_cli
from dexplore.cli import train as train_cli
from dexplore.learn.errors import LearnConfigError
from dexplore.learn.train_config import PresetError, load_preset, preset_names
from conftest import TINY_TRAIN as TINY, user_error


def _refused(capsys, status: int, prog: str, pattern: str) -> None:
    """A command's return ``status`` is 2 and its stderr (read from ``capsys``) holds one line
    ``prog: error: MESSAGE`` with ``pattern`` in MESSAGE."""
    assert status == 2
    msg = user_error(capsys.readouterr().err, prog)
    assert re.search(pattern, msg), msg


def _console_scripts() -> list[tuple[str, str]]:
    """(name, module) of every console script pyproject.toml declares, so a new command is covered."""
    import tomllib
    from pathlib import Path

    scripts = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]["scripts"]
    return sorted((name, target.split(":")[0]) for name, target in scripts.items())


@pytest.mark.parametrize("script,module", _console_scripts())
def test_help(script, module):
    """--help works and names the command as its console script, not the module's file path
    (``python -m`` runs it with sys.argv[0] = the file)."""
    out = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    first = out.stdout.lstrip().splitlines()[0]
    assert first.startswith(f"usage: {script} "), first


@pytest.mark.parametrize("name", preset_names())
def test_every_preset_constructs(name):
    cfg = load_preset(name).validate()
    assert cfg.env.world_count >= 1


def test_config_of_an_older_run_keeps_the_task_it_trained():
    """A train_config.json written before a field existed reads back with the value that run
    used, not today's default; a current one round-trips."""
    from dexplore.learn.train_config import TrainConfig, config_from_json, config_to_json

    cfg = TrainConfig()
    assert cfg.env.action_smoothing == 0.5
    data = json.loads(config_to_json(cfg))
    assert config_from_json(json.dumps(data)) == cfg
    del data["env"]["action_smoothing"]
    assert config_from_json(json.dumps(data)).env.action_smoothing == 1.0


def test_bad_preset(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[env]\nno_such_field = 1\n")
    with pytest.raises(PresetError, match="no_such_field"):
        load_preset(bad)
    with pytest.raises(PresetError, match="not found"):
        load_preset("no-such-preset")
    # the world's count, device and seed come from the task: naming them under [sim] is refused, not ignored
    bad.write_text("[sim]\nsubsteps = 2\nworld_count = 3\nseed = 1\n")
    with pytest.raises(PresetError, match=r"bad.toml: \[sim\] seed, world_count: the world takes these from the task"):
        load_preset(bad)


def test_sim_fields_set_by_the_task_are_refused():
    from dexplore.cli.train import parse_args

    with pytest.raises(LearnConfigError, match=r"^--sim.world-count \(use --world-count\), --sim.device \(use --device\)"):
        parse_args(["--preset", "quickstart", "--sim.world-count", "3", "--sim.device=cpu"])
    cfg, _ = parse_args(["--preset", "quickstart", "--world-count", "3", "--sim.substeps", "2"])
    assert (cfg.env.world_count, cfg.sim.substeps) == (3, 2)


def test_train_resume_eval_plot(tmp_path, capsys):
    run = tmp_path / "run"
    assert train_cli.main(TINY + ["--iterations", "2", "--run-dir", str(run)]) == 0
    for f in ("train_config.json", "provenance.json", "metrics.jsonl", "checkpoints/latest", "eval/summary.json",
              "eval/train.json", "eval/train.csv", "eval/table1.md"):
        assert (run / f).exists(), f
    prov = json.loads((run / "provenance.json").read_text())
    assert len(prov["corpus_hash"]) == 64 and prov["versions"]["newton"] == "1.8.0"
    assert prov["versions"]["dexplore"]
    src = train_cli.source_revision()
    if src is not None:  # a git checkout (CI's clone is one): the run names its commit
        assert prov["source"] == src and len(src["commit"]) == 40
    assert len((run / "metrics.jsonl").read_text().splitlines()) == 2
    summary = json.loads((run / "eval/summary.json").read_text())
    assert 0.0 <= summary["splits"]["train"]["success_rate"] <= 100.0
    # resume continues the same run to the new total
    assert train_cli.main(["--resume", str(run), "--iterations", "3", "--no-evaluate"]) == 0
    lines = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert [x["iteration"] for x in lines] == [1, 2, 3]
    assert [x.get("resumed") for x in lines] == [None, None, 1.0]  # marked for the plots
    assert plot_cli.resume_times(lines) == [lines[2]["time_s"]]
    # a flag that would change the resumed run is refused, named, before anything is written
    _refused(capsys, train_cli.main(["--resume", str(run), "--seed", "5", "--no-rse"]), "dexplore-train",
             r"--seed: the run has \d+, given 5; --no-rse: the run has True")
    _refused(capsys, train_cli.main(["--resume", str(run), "--run-dir", str(tmp_path / "other")]), "dexplore-train",
             r"^--resume .* continues that run in its own folder; --run-dir .*other names another")
    _refused(capsys, train_cli.main(["--resume", str(run), "--overwrite"]), "dexplore-train",
             r"^--resume .* continues that run and --overwrite would delete it")
    assert [json.loads(x)["iteration"] for x in (run / "metrics.jsonl").read_text().splitlines()] == [1, 2, 3]
    # the resumed plan (3 iterations, no evaluation) is now the run's: resumed again without flags,
    # it has nothing left to train and says so
    saved = json.loads((run / "train_config.json").read_text())
    assert (saved["iterations"], saved["evaluate"]) == (3, False)
    capsys.readouterr()
    assert train_cli.main(["--resume", str(run)]) == 0
    assert "iteration 3 is at or past the run's total of 3, so there is nothing to train" in capsys.readouterr().out
    assert len((run / "metrics.jsonl").read_text().splitlines()) == 3
    assert eval_cli.main([str(run), "--split", "train", "--max-sequences", "1", "--device", "cpu"]) == 0
    # two rollouts per sequence: one row per rollout, the overall row says how many
    assert eval_cli.main([str(run), "--split", "train", "--max-sequences", "1", "--device", "cpu", "--repeats", "2",
                          "--out", str(tmp_path / "rep")]) == 0
    rep = json.loads((tmp_path / "rep/eval/train.json").read_text())
    assert rep["overall"]["rollouts"] == 2 and [r["repeat"] for r in rep["sequences"]] == [0, 1]
    with pytest.raises(SystemExit) as bad:
        eval_cli.main([str(run), "--repeats", "0"])
    assert bad.value.code == 2
    # other physics (a sim-to-sim check): its own folder, the overrides recorded, the run's eval kept
    own = (run / "eval/summary.json").read_text()
    assert eval_cli.main([str(run), "--split", "train", "--max-sequences", "1", "--device", "cpu",
                          "--sim", "substeps=2", "friction=0.6"]) == 0
    assert "physics changed from the run's: substeps 4 -> 2, friction" in capsys.readouterr().out
    other = json.loads((run / "sim-substeps=2-friction=0.6/eval/summary.json").read_text())
    assert other["sim_overrides"] == {"substeps": 2, "friction": 0.6}
    assert "[sim substeps=2, friction=0.6]" in (run / "sim-substeps=2-friction=0.6/eval/table1.md").read_text()
    assert (run / "eval/summary.json").read_text() == own
    for bad_sim, said in ((["world_count=3"], "KEY one of the SimConfig fields"), (["substeps=zero"], "takes int"),
                          (["substeps=0"], "--sim substeps=0: SimConfig: substeps must be >= 1")):
        assert eval_cli.main([str(run), "--device", "cpu", "--sim", *bad_sim]) == 2
        assert said in capsys.readouterr().err
    assert plot_cli.main([str(run)]) == 0
    assert (run / "plots/learning_curves.png").stat().st_size > 10_000
    assert (run / "plots/scopes.png").stat().st_size > 5_000
    # a fresh run into a folder holding one is refused before anything is written ...
    before = (run / "metrics.jsonl").read_text()
    capsys.readouterr()
    _refused(capsys, train_cli.main(TINY + ["--iterations", "1", "--run-dir", str(run), "--no-evaluate"]),
             "dexplore-train", rf"^{re.escape(str(run))} already holds a run \(metrics.jsonl.*--resume.*--overwrite")
    assert (run / "metrics.jsonl").read_text() == before
    # ... and --overwrite replaces it: nothing of the old run is left beside the new one
    (run / "notes.txt").write_text("the user's own file")
    assert train_cli.main(TINY + ["--iterations", "1", "--run-dir", str(run), "--no-evaluate", "--overwrite"]) == 0
    assert [json.loads(x)["iteration"] for x in (run / "metrics.jsonl").read_text().splitlines()] == [1]
    assert sorted(p.name for p in (run / "checkpoints").glob("model_*.pt")) == ["model_000001.pt"]
    assert not (run / "eval").exists() and not (run / "plots").exists()
    assert (run / "notes.txt").read_text() == "the user's own file"
    # a results folder without checkpoints: metrics plus the exported scope state
    slim = tmp_path / "slim"
    slim.mkdir()
    (slim / "metrics.jsonl").write_text((run / "metrics.jsonl").read_text())
    plot_cli.export_scopes(run, slim / "scopes.pt")
    assert (slim / "scopes.pt").stat().st_size < 1_000_000
    assert plot_cli.main([str(slim)]) == 0
    assert (slim / "plots/scopes.png").stat().st_size > 5_000
    # an unpacked run.tgz: an exported policy (no scope state) in checkpoints/ beside scopes.pt;
    # the heatmap comes from scopes.pt, and without it is skipped with a line saying why
    from dexplore.learn.checkpoint import latest_checkpoint, write_latest
    from dexplore.learn.policy_file import export_policy

    (slim / "checkpoints").mkdir()
    export_policy(latest_checkpoint(run / "checkpoints"), slim / "checkpoints/policy.pt")
    write_latest(slim / "checkpoints", "policy.pt")
    (slim / "plots/scopes.png").unlink()
    assert plot_cli.main([str(slim)]) == 0
    assert (slim / "plots/scopes.png").stat().st_size > 5_000
    with pytest.raises(ValueError, match=r"policy.pt: holds no scope state"):
        plot_cli.export_scopes(slim, tmp_path / "none.pt")
    (slim / "scopes.pt").rename(tmp_path / "kept_scopes.pt")
    (slim / "plots/scopes.png").unlink()
    assert plot_cli.main([str(slim)]) == 0
    assert "no scope state in policy.pt and no scopes.pt" in capsys.readouterr().out
    assert not (slim / "plots/scopes.png").exists()
    shutil.rmtree(slim / "checkpoints")
    (tmp_path / "kept_scopes.pt").rename(slim / "scopes.pt")
    (slim / "scopes.pt").write_bytes(b"not a torch file")
    capsys.readouterr()
    _refused(capsys, plot_cli.main([str(slim)]), "dexplore-plot", r"scopes.pt: not a readable scope state")
    torch.save({"kappa": torch.zeros(1)}, slim / "scopes.pt")
    _refused(capsys, plot_cli.main([str(slim)]), "dexplore-plot", r"scopes.pt: not a scope state \(missing \['lengths'")
    # the same folder with both files gzip-compressed, as experiments/results/ keeps them
    packed = tmp_path / "packed"
    packed.mkdir()
    (packed / "metrics.jsonl.gz").write_bytes(gzip.compress((run / "metrics.jsonl").read_bytes()))
    plot_cli.export_scopes(run, tmp_path / "scopes.pt")
    (packed / "scopes.pt.gz").write_bytes(gzip.compress((tmp_path / "scopes.pt").read_bytes()))
    assert plot_cli.read_metrics(packed) == plot_cli.read_metrics(run)
    assert plot_cli.main([str(packed), "--compare", str(run)]) == 0
    assert (packed / "plots/scopes.png").stat().st_size > 5_000
    assert (packed / "plots/success_vs_time.png").is_file()
    (packed / "scopes.pt.gz").write_bytes(b"not gzip")
    capsys.readouterr()
    _refused(capsys, plot_cli.main([str(packed)]), "dexplore-plot", r"scopes.pt.gz: not a readable scope state")
    with pytest.raises(FileNotFoundError, match=r"no metrics.jsonl \(or .gz\)"):
        plot_cli.read_metrics(tmp_path / "nowhere")
    # a malformed metrics file ends the command with one line naming it, before any plot is written
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "metrics.jsonl.gz").write_bytes(b"not gzip")
    _refused(capsys, plot_cli.main([str(bad)]), "dexplore-plot", r"metrics.jsonl.gz: not a readable gzip file")
    (bad / "metrics.jsonl.gz").write_bytes(gzip.compress(b'{"iteration": 1}\nnot json\n'))
    _refused(capsys, plot_cli.main([str(run), "--compare", str(bad), "--out", str(tmp_path / "bad_plots")]),
             "dexplore-plot", r"metrics.jsonl.gz:2: not a JSON line")
    assert not (tmp_path / "bad_plots").exists() and not (bad / "plots").exists()


def test_resume_of_a_non_run_fails(tmp_path, capsys):
    _refused(capsys, train_cli.main(["--resume", str(tmp_path)]), "dexplore-train",
             rf"^{re.escape(str(tmp_path / 'train_config.json'))} not found: not a run folder")
    # a damaged train_config.json is named, and left as it is
    (tmp_path / "train_config.json").write_text("not json")
    with pytest.raises(PresetError, match=r"train_config.json: not valid JSON"):
        train_cli.run_training(train_cli.parse_args(["--resume", str(tmp_path)])[0])
    assert train_cli.main(["--resume", str(tmp_path)]) == 2
    (tmp_path / "train_config.json").write_text("[1, 2]")
    with pytest.raises(PresetError, match=r"train_config.json: not a config"):
        train_cli.run_training(train_cli.parse_args(["--resume", str(tmp_path)])[0])
    assert (tmp_path / "train_config.json").read_text() == "[1, 2]"


def test_info_prints_tables(capsys):
    assert info_cli.main([]) == 0
    out = capsys.readouterr().out
    assert "| train |" in out and "| inspire |" in out and "| allegro |" in out


def test_bad_inputs_give_one_line_errors(tmp_path, capsys):
    assert train_cli.main(["--corpus", str(tmp_path / "nowhere"), "--no-evaluate"]) == 2
    err = capsys.readouterr().err
    assert "dexplore-train: error:" in err and "nowhere" in err and "Traceback" not in err
    bad = tmp_path / "spec.toml"
    bad.write_text("name = 'x'\n")
    assert train_cli.main(["--hand", str(bad), "--world-count", "1"]) == 2
    err = capsys.readouterr().err
    assert "missing required field" in err and str(bad) in err
    assert train_cli.main(["--preset", "no-such-preset"]) == 2
    assert "not found" in capsys.readouterr().err
    run = tmp_path / "badsim"
    assert train_cli.main(["--sim.wrist-frame", "sideways", "--run-dir", str(run)]) == 2
    assert "wrist_frame 'sideways' is not root/world" in capsys.readouterr().err
    assert not run.exists()  # rejected before the run folder is written
    assert train_cli.main(["--ppo.init-noise-std-per-action", "0.5", "0.2", "--run-dir", str(run)]) == 2
    assert "has 2 entries; inspire has 12 actions" in capsys.readouterr().err
    assert train_cli.main(["--ppo.init-noise-std-per-action", "0.5", "-0.2", "--run-dir", str(run)]) == 2
    assert "init_noise_std_per_action entries must be > 0" in capsys.readouterr().err
    assert not run.exists()


def test_source_revision_outside_a_checkout(tmp_path):
    assert train_cli.source_revision(tmp_path) is None



def test_success_axis_zooms_on_small_rates():
    top = plot_cli.success_axis_top
    assert top(0.0) == 0.05 and top(0.03) == 0.05  # at least 0.05
    assert top(0.075) == pytest.approx(0.10)  # 0.094 rounded up to 0.05
    assert top(0.2) == pytest.approx(0.25) and top(0.4) == pytest.approx(0.5)
    assert top(0.41) == 1.0 and top(0.95) == 1.0  # near the target the whole range


def test_first_line_says_when_max_sequences_leaves_sequences_out():
    """A preset's --max-sequences (quickstart: 4) on a larger corpus is said on the run's first
    line, with how to take all; a run on the whole split says only the count."""
    assert train_cli.sequences_phrase(4, 378, "train") == \
        "4 of 378 train sequences (--max-sequences 4; 0 takes all)"
    assert train_cli.sequences_phrase(36, 36, "train") == "36 train sequences"
