"""Sweep files: a grid over training-config fields times seeds, expanded into named runs.

A sweep is a TOML file (``experiments/sweeps/<name>.toml``)::

    name = "rse_ablation"
    preset = "paper-inspire"          # optional: a preset of dexplore-train
    seeds = [0, 1]
    args = ["--iterations", "200"]    # optional: extra arguments for every run
    [grid]                            # every combination of these values is one run per seed
    hand = ["inspire", "allegro"]
    rse = [true, false]

Grid keys are ``dexplore-train`` config fields (dotted for nested ones, e.g.
``ppo.learning_rate``); booleans become ``--key`` / ``--no-key`` flags.
"""

from __future__ import annotations

import itertools
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["SweepError", "SweepRun", "SweepSpec", "load_sweep", "find_sweep", "SWEEP_DIR"]

SWEEP_DIR = Path(__file__).resolve().parents[2] / "experiments" / "sweeps"


class SweepError(ValueError):
    """A sweep file is missing or malformed."""


@dataclass(frozen=True)
class SweepRun:
    """One expanded run of a sweep."""

    name: str
    """Run name: the sweep name, the grid values and the seed, e.g. ``hand-inspire_rse-false_seed0``."""
    overrides: dict
    """Grid field -> value for this run."""
    seed: int
    args: tuple[str, ...]
    """``dexplore-train`` arguments (without ``--run-dir``)."""


@dataclass(frozen=True)
class SweepSpec:
    name: str
    grid: dict = field(default_factory=dict)
    seeds: tuple[int, ...] = (0,)
    preset: str | None = None
    args: tuple[str, ...] = ()
    source: Path | None = None

    def runs(self) -> list[SweepRun]:
        keys = list(self.grid)
        combos = itertools.product(*(self.grid[k] for k in keys)) if keys else [()]
        out = []
        for values in combos:
            over = dict(zip(keys, values))
            for seed in self.seeds:
                tag = "_".join(f"{k.split('.')[-1]}-{_tag(v)}" for k, v in over.items())
                name = f"{tag}_seed{seed}" if tag else f"seed{seed}"
                args = []
                if self.preset:
                    args += ["--preset", self.preset]
                args += list(self.args)
                for k, v in over.items():
                    args += _flag(k, v)
                args += ["--seed", str(seed)]
                out.append(SweepRun(name=name, overrides=over, seed=seed, args=tuple(args)))
        return out


def _tag(v) -> str:
    return str(v).lower().replace("/", "-").replace(" ", "")


def _flag(key: str, value) -> list[str]:
    opt = key.replace("_", "-")
    if isinstance(value, bool):
        if "." in opt:
            head, tail = opt.rsplit(".", 1)
            return [f"--{opt}" if value else f"--{head}.no-{tail}"]
        return [f"--{opt}" if value else f"--no-{opt}"]
    if isinstance(value, (list, tuple)):
        return [f"--{opt}", *map(str, value)]
    return [f"--{opt}", str(value)]


def find_sweep(name_or_path: str | Path) -> Path:
    """A sweep file by path, or by name in ``experiments/sweeps``."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    cand = SWEEP_DIR / f"{name_or_path}.toml"
    if cand.is_file():
        return cand
    known = sorted(f.stem for f in SWEEP_DIR.glob("*.toml")) if SWEEP_DIR.is_dir() else []
    raise SweepError(f"sweep {str(name_or_path)!r} not found (not a file, and not one of {known} in {SWEEP_DIR})")


def load_sweep(name_or_path: str | Path) -> SweepSpec:
    path = find_sweep(name_or_path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise SweepError(f"{path}: cannot read sweep file: {e}") from e
    unknown = set(data) - {"name", "grid", "seeds", "preset", "args"}
    if unknown:
        raise SweepError(f"{path}: unknown keys {sorted(unknown)}")
    grid = data.get("grid", {})
    if not isinstance(grid, dict) or not all(isinstance(v, list) and v for v in grid.values()):
        raise SweepError(f"{path}: [grid] must map each field to a non-empty list of values")
    seeds = data.get("seeds", [0])
    if not isinstance(seeds, list) or not seeds or not all(isinstance(s, int) for s in seeds):
        raise SweepError(f"{path}: seeds must be a non-empty list of integers")
    args = data.get("args", [])
    if not isinstance(args, list) or not all(isinstance(a, str) for a in args):
        raise SweepError(f"{path}: args must be a list of strings")
    return SweepSpec(
        name=str(data.get("name", path.stem)),
        grid=grid,
        seeds=tuple(seeds),
        preset=data.get("preset"),
        args=tuple(args),
        source=path,
    )
