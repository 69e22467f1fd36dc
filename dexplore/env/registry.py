"""Registry of tracking tasks with their default configs (MuJoCo Playground style).

``make(name, corpus=None, **env_overrides)`` builds a registered task on the bundled corpus
(or the one given); ``tasks()`` lists the names. Every registered task is made, reset and
stepped by one parameterized test.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from dexplore.sim.config import SimConfig

from .config import EnvConfig

__all__ = ["TaskSpec", "register", "tasks", "task_spec", "make"]


@dataclass(frozen=True)
class TaskSpec:
    name: str
    env: EnvConfig
    sim: SimConfig
    description: str = ""


_TASKS: dict[str, TaskSpec] = {}


def register(spec: TaskSpec) -> TaskSpec:
    if spec.name in _TASKS:
        raise ValueError(f"task {spec.name!r} is already registered")
    _TASKS[spec.name] = spec
    return spec


def tasks() -> list[str]:
    return sorted(_TASKS)


def task_spec(name: str) -> TaskSpec:
    if name not in _TASKS:
        raise KeyError(f"unknown task {name!r}; registered: {', '.join(tasks())}")
    return _TASKS[name]


def make(name: str, corpus=None, sim_overrides: dict | None = None, **env_overrides):
    """Build the registered task ``name`` (a :class:`DexploreEnv`)."""
    from dexplore.assets import load_hand
    from dexplore.data.corpus import load_corpus

    from .task import DexploreEnv

    spec = task_spec(name)
    env_cfg = replace(spec.env, **env_overrides)
    sim_cfg = replace(spec.sim, **(sim_overrides or {}))
    return DexploreEnv(load_hand(env_cfg.hand), corpus if corpus is not None else load_corpus().split("train"),
                       env_cfg, sim_cfg)


for _hand in ("inspire", "allegro"):
    register(TaskSpec(f"track-{_hand}", EnvConfig(hand=_hand), SimConfig(world_count=1),
                      f"Track human MoCap with the {_hand} hand, RSE on (the paper's Dexplore)."))
    register(TaskSpec(f"track-{_hand}-norse", EnvConfig(hand=_hand, rse=False), SimConfig(world_count=1),
                      f"The w/o-RSE ablation on the {_hand} hand: fixed envelopes, uniform weights and starts."))
