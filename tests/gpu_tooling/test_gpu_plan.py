"""The current GPU plan (experiments/gpu/README.md) names `dexplore-train` flags for runs on a
lent machine whose minutes are scarce: every flag set of the plan must parse into a valid
config here, so that a typo fails in CI and not on the GPU."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from dexplore.cli.train import parse_args

PLAN = Path(__file__).resolve().parents[2] / "experiments" / "gpu" / "README.md"


def current_plan_flags() -> list[str]:
    """The EXTRA="..." flag sets of the first "Plan for the next session" section (up to the
    first older plan kept "for reference")."""
    text = PLAN.read_text()
    start = text.index("Plan for the next session")
    end = text.find("plan, for reference", start)
    section = text[start:end if end > 0 else None]
    return [x for x in re.findall(r'EXTRA="([^"]*)"', section) if x != "..."]  # "...": the template


def test_the_plan_names_runs():
    assert len(current_plan_flags()) >= 2


@pytest.mark.parametrize("extra", current_plan_flags())
def test_plan_flags_parse_into_a_valid_config(extra):
    cfg, preset = parse_args(["--preset", "gpu", *shlex.split(extra)])
    assert preset == "gpu"
    cfg.validate()
