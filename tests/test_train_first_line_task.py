"""dexplore-train's first line names the task: RSE on or off, or the strict tracker."""

from __future__ import annotations

from dexplore.cli import train as train_cli
from dexplore.env.config import EnvConfig


def test_first_line_names_the_strict_task_without_rse():
    """The strict tracker runs without RSE whatever --rse says, so its first line says so."""
    from dexplore.env.config import EnvConfig

    assert train_cli.task_phrase(EnvConfig()) == "RSE on"
    assert train_cli.task_phrase(EnvConfig(rse=False)) == "RSE off"
    assert train_cli.task_phrase(EnvConfig(task="strict")) == "strict tracker (fixed envelopes, no RSE)"
