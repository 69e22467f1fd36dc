"""`DistillConfig`: everything `dexplore-distill` runs, and its presets
(``experiments/presets/distill/*.toml``, same TOML rules as the training presets).

The task (hand, corpus, env and physics settings) is not here: it is the teacher run's
(``RUN/train_config.json``), so the student trains in the envs its teacher trained in. Only the
world count, device and seed of that env are the distillation's own.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

from dexplore.env.student_obs import StudentObsConfig
from dexplore.learn.errors import LearnConfigError
from dexplore.learn.student import StudentConfig
from dexplore.learn.train_config import PRESET_DIR, PresetError, _apply, read_preset_file

__all__ = ["DaggerConfig", "DistillConfig", "DISTILL_PRESET_DIR", "load_distill_preset", "distill_preset_names",
           "distill_config_to_json", "distill_config_from_json"]

DISTILL_PRESET_DIR = PRESET_DIR / "distill"


@dataclass(frozen=True)
class DaggerConfig:
    """The DAgger loop: rollouts in which teacher and student share the acting, then regression
    of the student onto the teacher's labels."""

    num_steps_per_env: int = 16
    """Control steps collected per world between two updates."""
    num_learning_epochs: int = 2
    """Passes over the collected steps per update."""
    num_mini_batches: int = 4
    """Mini-batches per epoch; must divide num_steps_per_env * world_count."""
    learning_rate: float = 3e-4
    """Adam learning rate (fixed)."""
    max_grad_norm: float = 1.0
    """Global gradient-norm clip."""
    teacher_mix_start: float = 1.0
    """Chance [0, 1] that a world's step executes the teacher's action at iteration 0 (else the
    student's, from its prior); falls linearly to 0 over ``teacher_mix_iterations``."""
    teacher_mix_iterations: int = 100
    """Iterations over which the teacher's share goes to 0 (the student then acts alone)."""
    beta_start: float = 1e-4
    """KL weight at iteration 0."""
    beta_end: float = 1e-2
    """KL weight after ``beta_ramp_iterations`` (raised linearly, then held)."""
    beta_ramp_iterations: int = 500
    """Iterations of the KL weight's ramp."""

    def validate(self) -> "DaggerConfig":
        def need(ok: bool, msg: str) -> None:
            if not ok:
                raise LearnConfigError(f"DaggerConfig.{msg}")

        need(self.num_steps_per_env >= 1, f"num_steps_per_env must be >= 1, got {self.num_steps_per_env}")
        need(self.num_learning_epochs >= 1, f"num_learning_epochs must be >= 1, got {self.num_learning_epochs}")
        need(self.num_mini_batches >= 1, f"num_mini_batches must be >= 1, got {self.num_mini_batches}")
        need(self.learning_rate > 0, f"learning_rate must be > 0, got {self.learning_rate}")
        need(self.max_grad_norm > 0, f"max_grad_norm must be > 0, got {self.max_grad_norm}")
        need(0.0 <= self.teacher_mix_start <= 1.0, f"teacher_mix_start must be in [0, 1], got {self.teacher_mix_start}")
        need(self.teacher_mix_iterations >= 1, f"teacher_mix_iterations must be >= 1, got {self.teacher_mix_iterations}")
        need(0.0 <= self.beta_start <= self.beta_end, f"beta_start/beta_end: need 0 <= beta_start <= beta_end, got "
             f"{self.beta_start}, {self.beta_end}")
        need(self.beta_ramp_iterations >= 1, f"beta_ramp_iterations must be >= 1, got {self.beta_ramp_iterations}")
        return self

    def teacher_mix(self, iteration: int) -> float:
        """The teacher's share of the acting at ``iteration`` (0-based)."""
        return self.teacher_mix_start * max(0.0, 1.0 - iteration / self.teacher_mix_iterations)


@dataclass(frozen=True)
class DistillConfig:
    """Distill a dexplore-train teacher into the vision student with DAgger."""

    teacher: Path | None = None
    """The teacher: a dexplore-train run folder (its latest checkpoint) or a checkpoint file in one."""
    world_count: int = 4096
    """Parallel worlds of the distillation env."""
    device: str = "auto"
    """"auto" (cuda:0 when CUDA is present, else cpu), "cpu" or "cuda:N"."""
    seed: int = 0
    """Seed of the env, the student's initial weights, its latents and the goal masks."""
    goal: str = "random"
    """Goal groups in training: "random" (each group given per episode with
    ``student_obs.goal_probability``), or fixed: "all", "none", "wrist", a comma list."""
    iterations: int = 500
    """DAgger iterations (a total: a resumed run finishes the same plan)."""
    time_budget_s: float | None = None
    """Stop after this much wall time [s] (checkpointing on the way out)."""
    run_dir: Path | None = None
    """Run folder (default: runs/distill-<teacher folder name>-seed<seed>)."""
    resume: Path | None = None
    """Continue the distillation in this folder from its latest checkpoint, with its saved config;
    only --iterations, --time-budget-s, --evaluate/--no-evaluate, --device and the progress-bar flag
    may be given with it."""
    overwrite: bool = False
    """Start afresh in a run folder that already holds a run, deleting that run's files first."""
    evaluate: bool = True
    """Evaluate the final student on eval_splits (writes RUN/eval/)."""
    eval_splits: tuple[str, ...] = ("train", "test")
    """Splits evaluated at the end."""
    eval_max_sequences: int = 0
    """Evaluate on the first N sequences of each split only (0: all)."""
    eval_goal: str = "all"
    """Goal groups given to the student in the final evaluation ("all", "none", a comma list)."""
    save_interval: int = 50
    """Write a checkpoint every this many iterations (and always at the end)."""
    keep_checkpoints: int = 3
    """Keep the newest this many model_<iteration>.pt files (0: keep all)."""
    progress_bar: bool = True
    tensorboard: bool = True
    student_obs: StudentObsConfig = field(default_factory=StudentObsConfig)
    student: StudentConfig = field(default_factory=StudentConfig)
    dagger: DaggerConfig = field(default_factory=DaggerConfig)

    def validate(self) -> "DistillConfig":
        from dexplore.env.student_obs import parse_goals

        if self.world_count < 1 or self.seed < 0:
            raise LearnConfigError(f"--world-count must be >= 1 and --seed >= 0, got {self.world_count} and {self.seed}")
        if self.iterations < 0 or self.save_interval < 1 or self.keep_checkpoints < 0:
            raise LearnConfigError(f"--iterations must be >= 0, --save-interval >= 1 and --keep-checkpoints >= 0, got "
                                   f"{self.iterations}, {self.save_interval}, {self.keep_checkpoints}")
        if self.time_budget_s is not None and self.time_budget_s <= 0:
            raise LearnConfigError(f"--time-budget-s must be > 0, got {self.time_budget_s}")
        if self.eval_max_sequences < 0:
            raise LearnConfigError(f"--eval-max-sequences must be >= 0 (0: all), got {self.eval_max_sequences}")
        if not (self.device in ("auto", "cpu") or self.device.startswith("cuda")):
            raise LearnConfigError(f"--device must be auto, cpu or cuda:N, got {self.device!r}")
        if self.goal != "random":
            parse_goals(self.goal)
        parse_goals(self.eval_goal)
        if any(s not in ("train", "test", "all") for s in self.eval_splits):
            raise LearnConfigError(f"--eval-splits must be among train, test, all, got {self.eval_splits}")
        self.student_obs.validate()
        self.dagger.validate()
        return self


def distill_preset_names() -> list[str]:
    return sorted(p.stem for p in DISTILL_PRESET_DIR.glob("*.toml")) if DISTILL_PRESET_DIR.is_dir() else []


def load_distill_preset(name_or_path: str | Path, base: DistillConfig | None = None) -> DistillConfig:
    """A distillation preset applied on top of ``base`` (default: the DistillConfig defaults)."""
    path, data = read_preset_file(name_or_path, DISTILL_PRESET_DIR, "distill preset")
    return _apply(base or DistillConfig(), data, str(path))


def distill_config_to_json(cfg: DistillConfig) -> str:
    def plain(v):
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, Path):
            return str(v)
        if isinstance(v, (tuple, list)):
            return [plain(x) for x in v]
        return v

    return json.dumps(plain(cfg), indent=2)


def distill_config_from_json(text: str, where: str) -> DistillConfig:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise PresetError(f"{where}: not valid JSON: {e}") from e
    if not isinstance(data, dict):
        raise PresetError(f"{where}: not a distillation config (a JSON object of DistillConfig fields)")
    return _apply(DistillConfig(), data, where)
