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

from dexplore.data.corpus import SPLITS
from dexplore.env.config import EnvConfig
from dexplore.learn.config import PPOConfig, RunnerConfig
from dexplore.learn.errors import LearnConfigError
from dexplore.sim.config import SET_BY_CALLER, SimConfig

__all__ = ["TrainConfig", "PresetError", "PRESET_DIR", "load_preset", "read_preset_file", "preset_names", "config_to_json",
           "config_from_json", "resume_config", "flags_given", "RESUME_OVERRIDES"]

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
    sequences: tuple[str, ...] = ()
    """Train on these sequences of the split only, by name (empty: all); --max-sequences then
    takes the first N of them. The final evaluation of the split covers the same sequences."""
    max_sequences: int = 0
    """Train on the first N sequences of the split only (0: all)."""
    iterations: int = 1500
    """PPO iterations (a total: a resumed run finishes the same plan)."""
    time_budget_s: float | None = None
    """Stop after this much wall time [s] (checkpointing on the way out)."""
    run_dir: Path | None = None
    """Run folder (default: runs/<hand>-<rse|norse>-seed<seed>)."""
    resume: Path | None = None
    """Continue the run in this folder from its latest checkpoint, with its saved config. Only
    --iterations, --time-budget-s, the evaluation, viewer and progress-bar flags and --device may
    be given with it (they become the run's: its train_config.json is updated); a flag that would
    change anything else about the run is refused, naming it."""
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
            raise LearnConfigError(f"--split must be train, test or all, got {self.split!r}")
        bad = [s for s in self.eval_splits if s not in SPLITS]
        if bad:  # here, not after training, where the final evaluation would first read them
            raise LearnConfigError(f"--eval-splits: unknown split(s) {', '.join(map(repr, bad))} "
                                   f"(known: {', '.join(SPLITS)})")
        if len(set(self.sequences)) != len(self.sequences) or not all(self.sequences):
            raise LearnConfigError(f"--sequences names each sequence once, got {list(self.sequences)}")
        if self.iterations < 0 or self.max_sequences < 0 or self.eval_max_sequences < 0:
            raise LearnConfigError("--iterations, --max-sequences and --eval-max-sequences must be >= 0")
        if not 0 <= self.viewer_port <= 65535 or self.viewer_worlds < 1:
            raise LearnConfigError(f"--viewer-port must be in 0..65535 (0: any free port) and --viewer-worlds >= 1, got "
                                   f"{self.viewer_port} and {self.viewer_worlds}")
        if self.time_budget_s is not None and self.time_budget_s <= 0:
            raise LearnConfigError(f"--time-budget-s must be > 0 [s], got {self.time_budget_s}")
        return self


def preset_names() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.toml")) if PRESET_DIR.is_dir() else []


def _tupled(value):
    """A TOML/JSON list, and every list inside it, as a tuple (the fields' type: e.g.
    ``tuple[tuple[int, ...], ...]``); other values unchanged."""
    return tuple(_tupled(v) for v in value) if isinstance(value, list | tuple) else value


def _apply(obj, values: dict, where: str):
    """dataclasses.replace, recursively, with type coercion of lists (nested ones too) to tuples
    and checks."""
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
                value = _tupled(value)
            if "Path" in hint and isinstance(value, str):
                value = Path(value)
            changes[key] = value
    return dataclasses.replace(obj, **changes)


def read_preset_file(name_or_path: str | Path, folder: Path, label: str = "preset") -> tuple[Path, dict]:
    """(path, TOML table) of a preset given by path or by name in ``folder``; PresetError naming
    the known ``label``s when there is none, or the file when it is not valid TOML."""
    path = Path(name_or_path)
    if not path.is_file():
        path = folder / f"{name_or_path}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in folder.glob("*.toml")) if folder.is_dir() else []
        raise PresetError(f"{label} {str(name_or_path)!r} not found (known: {', '.join(known)})")
    try:
        return path, tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise PresetError(f"{path}: not valid TOML: {e}") from e


def load_preset(name_or_path: str | Path, base: TrainConfig | None = None) -> TrainConfig:
    """A preset applied on top of ``base`` (default: the TrainConfig defaults)."""
    path, data = read_preset_file(name_or_path, PRESET_DIR)
    taken = sorted(k for k in SET_BY_CALLER if isinstance(data.get("sim"), dict) and k in data["sim"])
    if taken:  # the world is built from the task's values ([env] world_count / device, seed): refused, not ignored
        raise PresetError(f"{path}: [sim] {', '.join(taken)}: the world takes these from the task "
                          f"([env] world_count, device and seed)")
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
_ADDED_FIELDS = {("env", "action_smoothing"): 1.0, ("ppo", "bounds_loss_coef"): 0.0, ("ppo", "critic_learning_rate"): 0.0,
                 ("ppo", "value_clip_scale"): "absolute", ("env", "scope_failure_ratio"): "any"}


def config_from_json(text: str, where: str = "train_config.json") -> TrainConfig:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise PresetError(f"{where}: not valid JSON: {e}") from e
    if not isinstance(data, dict):
        raise PresetError(f"{where}: not a config (a JSON object of TrainConfig fields)")
    for (section, name), before in _ADDED_FIELDS.items():
        if isinstance(data.get(section), dict) and name not in data[section]:
            data[section][name] = before
    return _apply(TrainConfig(), data, where)


# What a resumed run may change: how long it goes on, how it ends (evaluation), what watches it
# (viewer, progress bar), and where it runs (a sweep hands a resumed run whichever device is
# free). Everything else is the run's.
RESUME_OVERRIDES = (("iterations",), ("time_budget_s",), ("evaluate",), ("eval_splits",), ("eval_max_sequences",),
                    ("viewer",), ("viewer_port",), ("viewer_worlds",), ("runner", "progress_bar"), ("env", "device"))
# where the run is (handled by the caller), and the world's fields that the task's flags set
_NOT_COMPARED = (("resume",), ("run_dir",), ("overwrite",)) + tuple(("sim", k) for k in SET_BY_CALLER)


def _leaves(cfg, prefix: tuple[str, ...] = ()):
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if dataclasses.is_dataclass(v):
            yield from _leaves(v, prefix + (f.name,))
        else:
            yield prefix + (f.name,), v


def _get(cfg, path: tuple[str, ...]):
    for name in path:
        cfg = getattr(cfg, name)
    return cfg


def _replace(cfg, path: tuple[str, ...], value):
    if len(path) == 1:
        return dataclasses.replace(cfg, **{path[0]: value})
    return dataclasses.replace(cfg, **{path[0]: _replace(getattr(cfg, path[0]), path[1:], value)})


def _flag(path: tuple[str, ...], value=None) -> str:
    """The command-line flag of a config field (the task's fields have no prefix); a switch set
    to False is named by its --no- form."""
    parts = [p.replace("_", "-") for p in (path[1:] if path[0] == "env" else path)]
    if value is False:
        parts[-1] = "no-" + parts[-1]
    return "--" + ".".join(parts)


def flags_given(argv: list[str]) -> set[tuple[str, ...]]:
    """The config fields a command line names (``--seed 2``, ``--no-rse``, ``--eval-splits=train``),
    whatever their values: a flag repeating a default is still asked for."""
    names = {}
    for path, value in _leaves(TrainConfig()):
        names[_flag(path)] = path
        if isinstance(value, bool):
            names[_flag(path, False)] = path
    given = set()
    for token in argv:
        if token.startswith("--"):
            name = "--" + token[2:].split("=", 1)[0].replace("_", "-")
            if name in names:
                given.add(names[name])
    return given


def resume_config(saved: TrainConfig, given: TrainConfig, where: str, preset: str | None = None,
                  preset_cfg: TrainConfig | None = None, argv: list[str] | None = None) -> TrainConfig:
    """The config of a resumed run: ``saved`` (the run's train_config.json, ``where``) with those
    fields of ``RESUME_OVERRIDES`` that the command line asks for, taken from ``given`` (its
    config); the others keep the run's values, so a run resumed with only ``--time-budget-s`` keeps
    its own total of iterations. Any other field the command line asks for, or its ``--preset``
    (whose config is ``preset_cfg``) sets, to a value other than the run's is refused
    (LearnConfigError), naming its flag, the run's value and the given one: a resumed run that
    silently dropped ``--seed 2`` or ``--no-rse`` would not be the run its command says.

    What the command line asks for is read from ``argv`` (the flags it names, see
    :func:`flags_given`) when given; without it (a config built in Python), from the fields of
    ``given`` that differ from the defaults or the preset."""
    default = TrainConfig()
    base = preset_cfg if preset_cfg is not None else default
    named = flags_given(argv) if argv is not None else None

    def on_command_line(path) -> bool:
        return path in named if named is not None else _get(given, path) != _get(base, path)

    conflicts = []
    for path, value in _leaves(given):
        if path in RESUME_OVERRIDES or path in _NOT_COMPARED:
            continue
        by_preset = bool(preset) and _get(base, path) != _get(default, path) and not on_command_line(path)
        if not (by_preset or on_command_line(path)):
            continue
        was = _get(saved, path)
        if _plain(value) != _plain(was):
            src = f" (from --preset {preset})" if by_preset else ""
            conflicts.append(f"{_flag(path, value)}{src}: the run has {_plain(was)!r}, given {_plain(value)!r}")
    if conflicts:
        allowed = ", ".join(_flag(p) for p in RESUME_OVERRIDES)
        raise LearnConfigError(f"{where}: --resume continues this run with its saved config, which these flags "
                               f"would change: " + "; ".join(conflicts) + f". A resumed run takes only {allowed}; "
                               f"start a new run (--run-dir) to change anything else")
    out = saved
    for path in RESUME_OVERRIDES:
        if on_command_line(path):
            out = _replace(out, path, _get(given, path))
    return out
