"""What the CLIs report as a user error (a clear one-line message, exit status 2) instead of
a traceback: every "bad input" error type of the package, each naming the file and the problem."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import NoReturn

__all__ = ["user_errors", "run_cli", "CliParser", "fail"]


class CliParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose errors are one line, ``prog: error: message (--help
    lists the options)``, exit status 2, instead of the whole usage block above the message."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (--help lists the options)\n")


def user_errors() -> tuple[type[BaseException], ...]:
    from dexplore.assets.hand_errors import HandSpecError
    from dexplore.assets.meshes import MeshError
    from dexplore.data.reference import ReferenceError
    from dexplore.data.robot_reference import RobotReferenceError
    from dexplore.deploy.errors import DeployError
    from dexplore.env.config import EnvConfigError
    from dexplore.eval.errors import EvalInputError
    from dexplore.learn.errors import CheckpointError, LearnConfigError, RunFolderError
    from dexplore.sim.config import SimConfigError
    from dexplore.sweep.spec import SweepError
    from dexplore.learn.train_config import PresetError
    from dexplore.viewer.errors import RolloutError

    return (HandSpecError, MeshError, ReferenceError, EnvConfigError, CheckpointError, LearnConfigError,
            SimConfigError, PresetError, SweepError, RolloutError, EvalInputError, RobotReferenceError,
            DeployError, RunFolderError)


def run_cli(prog: str, fn: Callable[[], int]) -> int:
    """Run ``fn``; a user error becomes ``prog: error: <message>`` on stderr and exit status 2."""
    try:
        return fn()
    except user_errors() as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2


def fail(prog: str, message: str) -> NoReturn:
    """Print ``prog: error: message`` on stderr and exit with status 2, as ``run_cli`` reports a
    user error (for scripts that check their own input, e.g. the benchmarks under ``experiments/``)."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    raise SystemExit(2)
