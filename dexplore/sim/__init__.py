"""The Newton hand-object world: N parallel worlds (hand on a floating wrist, one object,
a table) stepped by SolverMuJoCo; the only layer that talks to Newton."""

from .builder import HandLayout, SimBuildError
from .config import SimConfig, SimConfigError, parse_overrides
from .randomize import Randomization
from .world import HandObjectWorld

__all__ = ["HandLayout", "HandObjectWorld", "Randomization", "SimBuildError", "SimConfig", "SimConfigError", "parse_overrides"]
