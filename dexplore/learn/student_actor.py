"""A distilled student as a policy any evaluation rollout can play: bound to the evaluation env it
builds its own `StudentObservation` (camera, goals fixed by the caller) and draws one latent eps
per world, then maps each step's teacher-layout observation (unused but for the goals it holds)
to the student's action from its prior."""

from __future__ import annotations

from pathlib import Path

import torch

from dexplore.env.student_obs import GOAL_GROUPS, StudentObsConfig, StudentObservation
from dexplore.learn.checkpoint import load_checkpoint
from dexplore.learn.errors import CheckpointError, RunFolderError
from dexplore.learn.student import StudentPolicy

__all__ = ["StudentActor", "load_student", "is_student_checkpoint"]


def is_student_checkpoint(ck: dict) -> bool:
    from dexplore.learn.dagger import STUDENT_KIND

    return ck.get("kind") == STUDENT_KIND


def _obs_config(d: dict) -> StudentObsConfig:
    from dexplore.learn.train_config import _apply

    return _apply(StudentObsConfig(), d, "checkpoint student_obs")


def load_student(checkpoint: Path, device: str, hand: str | None = None) -> tuple[StudentPolicy, dict]:
    """The student module (eval mode, on ``device``) of a dexplore-distill checkpoint, and the
    checkpoint; CheckpointError naming the file when it is not one, when it was distilled on
    another observation version (``dexplore_kernels.STUDENT_OBS_VERSION``), when its weights do not
    fit, or (``hand`` given: the name of the task's hand) when it was distilled for another hand."""
    ck = load_checkpoint(checkpoint, map_location=device)
    if not is_student_checkpoint(ck):
        raise CheckpointError(f"{checkpoint}: not a dexplore-distill student checkpoint")
    from dexplore.learn.dagger import check_observation_version

    if not isinstance(ck.get("dims"), dict):
        raise CheckpointError(f"{checkpoint}: a student checkpoint without its dims")
    check_observation_version(checkpoint, ck["dims"])
    if hand is not None and ck["dims"].get("hand") != hand:
        raise CheckpointError(f"{checkpoint}: the student was distilled for hand {ck['dims'].get('hand')!r}, its task is "
                              f"{hand!r}")
    try:
        student = StudentPolicy.from_spec(ck["student_spec"])
        student.load_state_dict(ck["student"])
    except (KeyError, TypeError, RuntimeError, ValueError) as e:
        raise CheckpointError(f"{checkpoint}: its student weights do not match its config "
                              f"({' '.join(str(e).split())[:300]})") from None
    return student.to(device).eval(), ck


class StudentActor:
    """``policy(obs) -> action`` for `dexplore.eval.rollout.evaluate`. ``goals``: the given goal
    groups; ``seed``: of the cameras and the per-world eps. Every world draws its own eps, so the
    repeats of a sequence play different prior samples; the cameras (pose, calibration error,
    depth and point noise) are keyed on the sequence each world plays when bound, so those
    repeats see the same camera and differ by their latent alone."""

    stochastic_per_world = True
    """Rollouts of the same sequence differ (their eps do), so repeats need no palm offset."""

    def __init__(self, student: StudentPolicy, ck: dict, goals: tuple[str, ...] = GOAL_GROUPS, seed: int = 0,
                 source: str | Path = "student"):
        self.student, self.ck, self.goals, self.seed, self.source = student, ck, tuple(goals), int(seed), source
        self.sobs = None

    def bind(self, env) -> None:
        from dexplore.learn.dagger import check_dims, student_dims

        cfg = _obs_config(self.ck["config"]["student_obs"])
        self.sobs = StudentObservation(env, cfg, goals=self.goals, seed=self.seed, camera_keys=env.seq.numpy())
        check_dims(self.source, self.ck["dims"], student_dims(self.sobs, env))
        self.env = env
        g = torch.Generator(device="cpu")
        g.manual_seed(self.seed + 29)
        self.eps = self.student.sample_eps(env.num_envs, generator=g).to(torch.device(env.device))
        self._first = True
        self.sobs.reset()

    @torch.no_grad()
    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        if self.sobs is None:
            raise RuntimeError("StudentActor: bind(env) first")
        if not self._first:
            self.sobs.update(self.env.done if self.env.auto_reset else self.env.no_worlds)
        self._first = False
        s = self.sobs
        return self.student.act(s.proprio, s.points, s.point_mask, s.goals, s.goal_mask, self.eps).clamp(-1.0, 1.0)


def student_run(target: Path) -> Path | None:
    """The dexplore-distill run folder of ``target`` (a run folder or a checkpoint in one), or None
    when it is not one."""
    target = Path(target)
    run_dir = target if target.is_dir() else target.parent.parent
    return run_dir if (run_dir / "distill_config.json").is_file() else None


def resolve_student_run(target: Path):
    """A student run folder (its latest checkpoint) or a checkpoint in one -> (run folder,
    checkpoint, the task's TrainConfig from ``teacher_task.json``). RunFolderError when ``target``
    is not in a student run, CheckpointError when there is no checkpoint, RunFolderError when
    ``teacher_task.json`` is missing, PresetError when it holds
    an invalid value (each naming the file)."""
    from dexplore.learn.checkpoint import latest_checkpoint
    from dexplore.learn.train_config import PresetError, config_from_json

    target = Path(target)
    run_dir = student_run(target)
    if run_dir is None:
        raise RunFolderError(f"{target}: not a dexplore-distill run folder or a checkpoint in one (no distill_config.json)")
    ckpt = latest_checkpoint(run_dir / "checkpoints") if target.is_dir() else target
    if ckpt is None or not Path(ckpt).is_file():
        raise CheckpointError(f"no checkpoint found at {target}")
    task = run_dir / "teacher_task.json"
    if not task.is_file():
        raise RunFolderError(f"{task} not found (the task the student was distilled in)")
    cfg = config_from_json(task.read_text(), str(task))
    try:
        cfg.validate()
    except ValueError as e:
        raise PresetError(f"{task}: {e}") from None
    return run_dir, Path(ckpt), cfg
