"""The Newton hand-object world: N parallel worlds (hand on a floating wrist, one object,
a table) stepped by SolverMuJoCo, and a depth camera per world; the only layer that talks to Newton."""

from .builder import HandLayout, SimBuildError
from .camera import CameraConfig, CameraConfigError, WorldCamera
from .config import SimConfig, SimConfigError, parse_overrides
from .randomize import Randomization
from .world import HandObjectWorld

__all__ = ["CameraConfig", "CameraConfigError", "WorldCamera", "HandLayout", "HandObjectWorld", "Randomization", "SimBuildError", "SimConfig", "SimConfigError", "parse_overrides"]
