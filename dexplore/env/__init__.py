"""dexplore.env: the vectorized reference-tracking task (observations, rewards,
terminations, resets, RSE scopes), on top of dexplore.sim and dexplore_kernels."""

from .config import EnvConfig, EnvConfigError
from .task import DexploreEnv, resolve_device

__all__ = ["DexploreEnv", "EnvConfig", "EnvConfigError", "resolve_device"]
from .registry import TaskSpec, make, register, task_spec, tasks  # noqa: E402

__all__ += ["TaskSpec", "make", "register", "task_spec", "tasks"]
