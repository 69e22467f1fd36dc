"""`dexplore-train --resume RUN`: the run's saved config, with only what a resumed run may change
(how long it goes on, its final evaluation, its viewer, its device) taken from the command line;
anything else the command line asks for, or its preset sets, differently from the run is refused
with the flag's name, the run's value and the given one."""

from __future__ import annotations

import pytest

from dexplore.cli.train import parse_args
from dexplore.learn.train_config import config_from_json, config_to_json, flags_given, load_preset, resume_config


def _resume(saved, argv, from_argv=True):
    given, preset = parse_args(argv)
    return resume_config(saved, given, "RUN/train_config.json", preset, load_preset(preset) if preset else None,
                         argv if from_argv else None)


# as a run folder holds it: written by a GPU run (device resolved), read back from JSON
SAVED = config_from_json(config_to_json(parse_args(
    ["--preset", "gpu", "--seed", "1", "--kinematic-weight-floor", "1", "--time-budget-s", "420", "--no-evaluate",
     "--device", "cuda:0"])[0]))


def test_only_what_is_asked_for_changes():
    cfg = _resume(SAVED, ["--resume", "RUN", "--time-budget-s", "300"])
    assert cfg.time_budget_s == 300
    assert cfg.iterations == SAVED.iterations == 100_000  # the gpu preset's total, not the bare default (1500)
    assert (cfg.env.seed, cfg.env.kinematic_weight_floor, cfg.env.world_count) == (1, 1.0, 4096)
    assert cfg.ppo == SAVED.ppo and cfg.sim == SAVED.sim
    kept = _resume(SAVED, ["--resume", "RUN"])
    assert kept == SAVED  # nothing asked: the run's own plan, budget included
    moved = _resume(SAVED, ["--resume", "RUN", "--iterations", "7", "--evaluate", "--device", "cuda:1", "--viewer",
                            "--runner.no-progress-bar"])
    assert (moved.iterations, moved.evaluate, moved.env.device, moved.viewer) == (7, True, "cuda:1", True)
    assert moved.runner.progress_bar is False and moved.runner.save_interval == SAVED.runner.save_interval
    # a flag given at its default value is still asked for (the bare default total is 1500, the
    # run's 100000; "auto" is the default device, the run's cuda:0)
    back = _resume(SAVED, ["--resume", "RUN", "--iterations", "1500", "--device=auto"])
    assert (back.iterations, back.env.device) == (1500, "auto")
    # a config built in Python (no command line): what differs from the defaults is what was asked
    api = _resume(SAVED, ["--resume", "RUN", "--iterations", "7"], from_argv=False)
    assert api.iterations == 7 and api.evaluate is False


def test_the_runs_own_values_may_be_repeated():
    """A sweep resumes an unfinished run with the grid flags that started it."""
    assert _resume(SAVED, ["--preset", "gpu", "--resume", "RUN", "--seed", "1", "--kinematic-weight-floor", "1"]) == SAVED


def test_a_change_to_the_run_is_refused_by_name():
    with pytest.raises(ValueError) as e:
        _resume(SAVED, ["--resume", "RUN", "--seed", "2", "--no-rse", "--sim.wrist-pos-scale", "0.04",
                        "--ppo.entropy-coef", "0.01"])
    msg = str(e.value)
    assert msg.startswith("RUN/train_config.json: --resume continues this run with its saved config")
    for part in ("--seed: the run has 1, given 2", "--no-rse: the run has True, given False",
                 "--sim.wrist-pos-scale: the run has 0.02, given 0.04", "--ppo.entropy-coef: the run has"):
        assert part in msg, part
    assert "A resumed run takes only --iterations, --time-budget-s" in msg


def test_a_flag_repeating_a_default_that_the_run_does_not_have_is_refused():
    with pytest.raises(ValueError, match=r"--seed: the run has 1, given 0"):
        _resume(SAVED, ["--resume", "RUN", "--seed", "0"])
    with pytest.raises(ValueError, match=r"--kinematic-weight-floor: the run has 1.0, given 0.0"):
        _resume(SAVED, ["--resume", "RUN", "--kinematic_weight_floor=0"])  # tyro takes either spelling


def test_flags_given_reads_names_not_values():
    assert flags_given(["--resume", "RUN", "--seed", "0", "--no-rse", "--sim.substeps=2", "--ppo.entropy_coef", "0",
                        "--not-a-flag"]) == {("resume",), ("env", "seed"), ("env", "rse"), ("sim", "substeps"),
                                             ("ppo", "entropy_coef")}


def test_a_preset_of_another_run_is_named_as_the_source():
    with pytest.raises(ValueError, match=r"--world-count \(from --preset quickstart\): the run has 4096, given 8"):
        _resume(SAVED, ["--preset", "quickstart", "--resume", "RUN"])
