"""Config rules, the plain-dict round trip checkpoints use, tyro --help from docstrings."""

from __future__ import annotations

import dataclasses

import pytest
import tyro

from dexplore.learn.config import PPOConfig, RunnerConfig, config_from_dict, config_to_dict
from dexplore.learn.errors import LearnConfigError


@pytest.mark.parametrize("change, message", [
    ({"gamma": 1.5}, "gamma"), ({"num_mini_batches": 0}, "num_mini_batches"), ({"schedule": "cosine"}, "schedule"),
    ({"learning_rate": 1.0}, "max_learning_rate"), ({"actor_hidden_dims": ()}, "actor_hidden_dims"),
    ({"entropy_coef": -0.1}, "entropy_coef"), ({"activation": "gelu"}, "activation")])
def test_ppo_config_rules(change, message):
    with pytest.raises(LearnConfigError, match=message):
        dataclasses.replace(PPOConfig(), **change).validate()


def test_runner_config_rules():
    with pytest.raises(LearnConfigError, match="save_interval"):
        RunnerConfig(save_interval=0).validate()


def test_plain_dict_round_trip():
    cfg = PPOConfig(actor_hidden_dims=(8, 4), schedule="fixed")
    d = config_to_dict(cfg)
    assert d["actor_hidden_dims"] == [8, 4]
    assert config_from_dict(PPOConfig, d) == cfg
    with pytest.raises(LearnConfigError, match="unknown keys"):
        config_from_dict(PPOConfig, {**d, "bogus": 1})


def test_tyro_help_shows_field_docs(capsys):
    with pytest.raises(SystemExit):
        tyro.cli(PPOConfig, args=["--help"])
    assert "GAE lambda" in capsys.readouterr().out
    assert tyro.cli(PPOConfig, args=["--gamma", "0.9"]).gamma == 0.9
