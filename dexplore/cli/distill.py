"""``dexplore-distill``: distill a dexplore-train teacher into the vision student (DAgger).

Examples::

    dexplore-distill --preset quickstart --teacher runs/quickstart    # minutes on a CPU
    dexplore-distill --teacher runs/inspire-rse-seed0 --world-count 4096 --time-budget-s 3600
    dexplore-distill --teacher RUN --goal wrist         # train with the wrist goal only
    dexplore-distill --resume runs/distill-inspire-rse-seed0-seed0   # continue (e.g. after a kill)

The student trains in its teacher's task (hand, corpus, env and physics settings, from the
teacher's ``train_config.json``); ``--world-count``, ``--device`` and ``--seed`` are the
distillation's own. ``dexplore-eval RUN`` then evaluates the student like any policy.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

__all__ = ["main", "parse_args", "run_distill", "load_teacher", "distill_task", "build_trainer"]

PROG = "dexplore-distill"
DISTILL_RUN_FILES = ("metrics.jsonl", "distill_config.json", "teacher_task.json")
"""Files of a student run folder (beside RUN_FOLDERS) that ``--overwrite`` deletes."""
_RESUME_FLAGS = ("--iterations", "--time-budget-s", "--evaluate", "--no-evaluate", "--device", "--progress-bar",
                 "--no-progress-bar", "--resume")


def _split_preset(argv):
    from .train import _split_preset as split

    return split(argv)


def parse_args(argv: list[str]):
    import tyro

    from dexplore.learn.distill_config import DistillConfig, distill_preset_names, load_distill_preset

    preset, rest = _split_preset(argv)
    base = load_distill_preset(preset) if preset else DistillConfig()
    desc = (__doc__ or "") + f"\nPresets (--preset NAME): {', '.join(distill_preset_names())}."
    return tyro.cli(DistillConfig, prog=PROG, default=base, args=rest, description=desc), preset, rest


def _named_flags(argv: list[str]) -> list[str]:
    return [a.split("=", 1)[0] for a in argv if a.startswith("--")]


def _resume_plan(cfg, rest: list[str]):
    """The saved config of ``cfg.resume`` with the few flags a resumed run may change; RunFolderError
    when it is not a student run folder, LearnConfigError naming any other flag given."""
    from dexplore.learn.distill_config import distill_config_from_json
    from dexplore.learn.errors import LearnConfigError, RunFolderError

    saved_path = Path(cfg.resume) / "distill_config.json"
    if not saved_path.is_file():
        raise RunFolderError(f"{saved_path} not found: not a dexplore-distill run folder")
    other = [f for f in _named_flags(rest) if f not in _RESUME_FLAGS]
    if other:
        raise LearnConfigError(f"--resume {cfg.resume} continues that run with its saved config; "
                               f"{', '.join(other)} would change it (a resumed run takes only "
                               f"{', '.join(f for f in _RESUME_FLAGS if f != '--resume')})")
    saved = distill_config_from_json(saved_path.read_text(), str(saved_path))
    given = set(_named_flags(rest))
    changes = {}
    for flag, name in (("--iterations", "iterations"), ("--time-budget-s", "time_budget_s"), ("--device", "device")):
        if flag in given:
            changes[name] = getattr(cfg, name)
    if given & {"--evaluate", "--no-evaluate"}:
        changes["evaluate"] = cfg.evaluate
    if given & {"--progress-bar", "--no-progress-bar"}:
        changes["progress_bar"] = cfg.progress_bar
    return dataclasses.replace(saved, **changes, resume=Path(saved_path.parent), run_dir=Path(saved_path.parent))


def _check_resumable(run_dir: Path) -> None:
    """Refuse, before anything is built, a run whose latest checkpoint holds a student of another
    observation version (`dexplore.learn.dagger.check_observation_version`); the resume itself
    names a missing or damaged checkpoint."""
    from dexplore.learn.checkpoint import latest_checkpoint, load_checkpoint
    from dexplore.learn.dagger import check_observation_version

    path = latest_checkpoint(Path(run_dir) / "checkpoints")
    if path is not None:
        dims = load_checkpoint(path).get("dims")
        check_observation_version(path, dims if isinstance(dims, dict) else {})


def distill_task(tcfg, cfg, device: str):
    """The teacher's task (its `TrainConfig`) with the distillation's world count, device and seed."""
    env_cfg = dataclasses.replace(tcfg.env, world_count=cfg.world_count, device=device, seed=cfg.seed)
    return dataclasses.replace(tcfg, env=env_cfg).validate()


def load_teacher(cfg, device: str):
    """(teacher module, teacher run dir, checkpoint path, the teacher's TrainConfig); refuses a
    missing teacher, a student checkpoint and a teacher whose policy does not fit its own task."""
    from dexplore.assets import load_hand
    from dexplore.env.hand_points import check_policy_inputs
    from dexplore.learn.checkpoint import load_checkpoint
    from dexplore.learn.errors import CheckpointError, LearnConfigError
    from dexplore.learn.policy_file import load_policy
    from dexplore.learn.run_folder import resolve_run

    if cfg.teacher is None:
        raise LearnConfigError("--teacher RUN is needed (a dexplore-train run folder or a checkpoint in one)")
    if not Path(cfg.teacher).exists():
        raise CheckpointError(f"--teacher {cfg.teacher}: no such run folder or checkpoint")
    if Path(cfg.teacher).is_dir() and (Path(cfg.teacher) / "distill_config.json").is_file():
        raise CheckpointError(f"{cfg.teacher}: a dexplore-distill student run, not a dexplore-train teacher")
    run_dir, ckpt, tcfg = resolve_run(Path(cfg.teacher))
    if load_checkpoint(ckpt).get("kind") is not None:
        raise CheckpointError(f"{ckpt}: a dexplore-distill student checkpoint, not a dexplore-train teacher")
    policy, ck = load_policy(ckpt, device)
    hand = load_hand(tcfg.env.hand)
    check_policy_inputs(ckpt, ck["model"]["actor.0.weight"].shape[1], hand, tcfg.env.horizons, tcfg.env.task)
    return getattr(policy, "__wrapped__", policy), run_dir, ckpt, tcfg, hand


def build_trainer(cfg, task, sequences, hand, teacher, run_dir: Path):
    """The distillation env (the teacher's task on ``sequences``), its student observation and
    the `DaggerTrainer` writing to ``run_dir``."""
    from dexplore.env.student_obs import StudentObservation, parse_goals
    from dexplore.learn.dagger import DaggerTrainer

    from .train import make_env

    t0 = time.time()
    env = make_env(task, sequences, hand)
    goals = None if cfg.goal == "random" else parse_goals(cfg.goal)
    sobs = StudentObservation(env, cfg.student_obs, goals=goals, seed=cfg.seed)
    print(f"{PROG}: env built in {time.time() - t0:.1f} s (teacher obs {env.num_obs}, student proprio "
          f"{sobs.proprio_dim}, {sobs.num_points} points, goals {sobs.goal_dims})", flush=True)
    sim2real = cfg.student_obs.camera.sim2real_summary()
    if sim2real:
        print(f"{PROG}: sim-to-real camera: {sim2real}", flush=True)
    return DaggerTrainer(env, sobs, teacher, cfg, run_dir)


def run_distill(cfg, rest: list[str]) -> Path:
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from dexplore.data.corpus import load_run_corpus
    from dexplore.env import resolve_device
    from dexplore.env.student_obs import parse_goals
    from dexplore.learn.dagger import write_run_files
    from dexplore.learn.train_config import config_to_json

    if cfg.resume is not None:
        if cfg.overwrite:
            from dexplore.learn.errors import RunFolderError

            raise RunFolderError(f"--resume {cfg.resume} continues that run and --overwrite would delete it")
        cfg = _resume_plan(cfg, rest)
        _check_resumable(cfg.resume)
    elif cfg.teacher is not None:  # distill_config.json names it so that --resume works from any directory
        cfg = dataclasses.replace(cfg, teacher=Path(cfg.teacher).resolve())
    cfg = cfg.validate()  # malformed options (camera, goals, schedules) fail here, before anything is built
    device = resolve_device(cfg.device)
    teacher, teacher_dir, teacher_ckpt, tcfg, hand = load_teacher(cfg, device)
    task = distill_task(tcfg, cfg, device)
    run_dir = Path(cfg.run_dir or Path("runs") / f"distill-{teacher_dir.resolve().name}-seed{cfg.seed}")
    corpus = load_run_corpus(task.corpus, task.references)
    train = corpus.subset(task.split, task.max_sequences, task.sequences)
    if cfg.resume is None:
        from dexplore.learn.run_folder import claim_run_folder

        claim_run_folder(run_dir, cfg.overwrite, PROG, files=DISTILL_RUN_FILES)
    print(f"{PROG}: teacher {teacher_ckpt} ({hand.name}), {len(train)} sequences, {cfg.world_count} worlds on "
          f"{device} ({wp.get_device(device).name}) -> {run_dir}", flush=True)
    trainer = build_trainer(cfg, task, train, hand, teacher, run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    if cfg.resume is not None:
        it = trainer.resume()
        print(f"{PROG}: resumed at iteration {it}", flush=True)
    write_run_files(run_dir, dataclasses.replace(cfg, resume=None), config_to_json(task))
    try:
        trainer.learn(cfg.iterations, cfg.time_budget_s)
    finally:
        trainer.close()
    if cfg.evaluate:
        from dexplore.eval.run_report import evaluate_run
        from dexplore.learn.dagger import STUDENT_KIND
        from dexplore.learn.student_actor import StudentActor

        ck = {"kind": STUDENT_KIND, "dims": trainer.dims, "config": {"student_obs": dataclasses.asdict(cfg.student_obs)}}
        actor = StudentActor(trainer.student, ck, goals=parse_goals(cfg.eval_goal), seed=cfg.seed, source=run_dir)
        evaluate_run(run_dir, actor, task, hand, corpus, device, splits=cfg.eval_splits,
                     max_sequences=cfg.eval_max_sequences, method=f"Dexplore (vision, goals {cfg.eval_goal})")
    return run_dir


def main(argv: list[str] | None = None) -> int:
    from .errors import run_cli

    def go() -> int:
        args = sys.argv[1:] if argv is None else list(argv)
        if not {"-h", "--help"} & set(args):
            print(f"{PROG}: loading Warp, Newton and torch...", file=sys.stderr, flush=True)
        cfg, _, rest = parse_args(args)
        from dexplore.sim.progress import KernelCompileProgress, progress_on_stderr

        with progress_on_stderr(PROG), KernelCompileProgress():
            run_distill(cfg, rest)
        return 0

    return run_cli(PROG, go)


if __name__ == "__main__":
    raise SystemExit(main())
