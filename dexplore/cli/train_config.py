"""`TrainConfig`: everything `dexplore-train` runs, and presets (``experiments/presets/*.toml``).

A preset is a TOML file whose top-level keys are `TrainConfig` fields and whose tables
(``[env]``, ``[sim]``, ``[ppo]``, ``[runner]``) set nested fields; command-line flags then
override the preset. The resolved config is written next to every run (train_config.json).
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import tyro

from dexplore.env.config import EnvConfig
from dexplore.learn.config import PPOConfig, RunnerConfig
from dexplore.sim.config import SimConfig

__all__ = ["TrainConfig", "PresetError", "PRESET_DIR", "load_preset", "preset_names", "config_to_json",
           "config_from_json"]

PRESET_DIR = Path(__file__).resolve().parents[2] / "experiments" / "presets"


class PresetError(ValueError):
    """A preset is missing or names a field that does not exist."""


@dataclass(frozen=True)
class TrainConfig:
    """Train a Dexplore tracking policy (PPO + reference-scoped exploration)."""

    env: Annotated[EnvConfig, tyro.conf.OmitArgPrefixes] = EnvConfig()
    """The task (its flags have no prefix: --hand, --world-count, --no-rse, ...)."""
    corpus: str | None = None
    """Corpus folder (default: the bundled synthetic corpus)."""
    references: tuple[str, ...] = ()
    """Reference .npz files to train on instead of a corpus folder."""
    split: str = "train"
    """Corpus split to train on: train, test or all."""
    max_sequences: int = 0
    """Train on the first N sequences of the split only (0: all)."""
    iterations: int = 1500
    """PPO iterations (a total: a resumed run finishes the same plan)."""
    time_budget_s: float | None = None
    """Stop after this much wall time [s] (checkpointing on the way out)."""
    run_dir: Path | None = None
    """Run folder (default: runs/<hand>-<rse|norse>-seed<seed>)."""
    resume: Path | None = None
    """Continue the run in this folder from its latest checkpoint (its saved config is used)."""
    overwrite: bool = False
    """Start afresh in a run folder that already holds a run, deleting that run's files first
    (metrics, checkpoints, evaluation, plots, TensorBoard events, configs). Without it such a
    folder is refused: a fresh run would otherwise mix its metrics into the old run's."""
    evaluate: bool = True
    """Evaluate the final policy on eval_splits (writes RUN/eval/)."""
    eval_splits: tuple[str, ...] = ("train", "test")
    """Splits evaluated at the end."""
    eval_max_sequences: int = 0
    """Evaluate on the first N sequences of each split only (0: all)."""
    viewer: bool = False
    """Stream a few training worlds to a viser page while training."""
    viewer_port: int = 8080
    viewer_worlds: int = 4
    sim: SimConfig = SimConfig(world_count=1)
    """The Newton world (its world_count, device and seed come from the task flags)."""
    ppo: PPOConfig = PPOConfig()
    runner: RunnerConfig = RunnerConfig()

    def validate(self) -> "TrainConfig":
        self.env.validate()
        self.sim.validate()  # world_count and device are the env's; the rest is checked before any run folder is written
        self.ppo.validate()
        self.runner.validate()
        if self.split not in ("train", "test", "all"):
            raise ValueError(f"split must be train, test or all, got {self.split!r}")
        if self.iterations < 0 or self.max_sequences < 0:
            raise ValueError("iterations and max_sequences must be >= 0")
        return self


def preset_names() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.toml")) if PRESET_DIR.is_dir() else []


def _apply(obj, values: dict, where: str):
    """dataclasses.replace, recursively, with type coercion of lists to tuples and checks."""
    fields = {f.name: f for f in dataclasses.fields(obj)}
    changes = {}
    hints = typing.get_type_hints(type(obj))
    for key, value in values.items():
        if key not in fields:
            raise PresetError(f"{where}: unknown field {key!r} (known: {', '.join(fields)})")
        cur = getattr(obj, key)
        if dataclasses.is_dataclass(cur):
            if not isinstance(value, dict):
                raise PresetError(f"{where}: [{key}] must be a table")
            changes[key] = _apply(cur, value, f"{where} [{key}]")
        else:
            hint = str(hints.get(key, ""))
            if isinstance(value, list):
                value = tuple(value)
            if "Path" in hint and isinstance(value, str):
                value = Path(value)
            changes[key] = value
    return dataclasses.replace(obj, **changes)


def load_preset(name_or_path: str | Path, base: TrainConfig | None = None) -> TrainConfig:
    """A preset applied on top of ``base`` (default: the TrainConfig defaults)."""
    path = Path(name_or_path)
    if not path.is_file():
        path = PRESET_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        raise PresetError(f"preset {str(name_or_path)!r} not found (known: {', '.join(preset_names())})")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise PresetError(f"{path}: not valid TOML: {e}") from e
    return _apply(base or TrainConfig(), data, str(path))


def _plain(v):
    if dataclasses.is_dataclass(v):
        return {f.name: _plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    if isinstance(v, Path):
        return str(v)
    return v


def config_to_json(cfg: TrainConfig) -> str:
    return json.dumps(_plain(cfg), indent=2)


# Fields added after runs were already written, with the value those runs trained with
# (a run folder's config lacks them): reading an older run back reproduces its task.
_ADDED_FIELDS = {("env", "action_smoothing"): 1.0}


def config_from_json(text: str, where: str = "train_config.json") -> TrainConfig:
    data = json.loads(text)
    for (section, name), before in _ADDED_FIELDS.items():
        if isinstance(data.get(section), dict) and name not in data[section]:
            data[section][name] = before
    return _apply(TrainConfig(), data, where)
