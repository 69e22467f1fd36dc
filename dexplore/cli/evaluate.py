"""``dexplore-eval RUN_OR_CHECKPOINT``: Table 1 metrics of a trained policy.

Deterministic rollouts (the policy mean) of every sequence of each split from its first
frame; writes ``<run>/eval/<split>.json`` and ``.csv`` (per sequence), ``summary.json``
and ``table1.md`` (the paper's layout: errors over successful rollouts / over all frames).
The per-sequence tables name, for each failed rollout, the limit its first violating frame
exceeded (``ended_by``), and the command prints their counts.

``--sim KEY=VALUE ...`` evaluates the policy in other physics than it was trained in (a
sim-to-sim check: ``--sim substeps=8`` asks whether the training physics was converged, and
``--sim friction=0.6`` how robust the policy is). Its results go to
``<run>/sim-KEY=VALUE.../eval/`` unless ``--out`` is given, so the run's own evaluation is
kept, and ``summary.json`` lists the overrides.

Beside each split's tables, ``<split>_phases.json`` / ``.txt`` count in which phase of the
reference the failed rollouts stop (`dexplore.eval.phases`); ``--tracking`` adds
``<split>_tracking.json`` / ``.txt``, how far the robot's fingertips are from the human's per phase
and object group (`dexplore.eval.tracking`). ``--noise-std S ...`` evaluates with the training's
action noise instead (`dexplore.eval.noisy`; writes ``<split>_noisy.json`` / ``.txt`` only). The
analysis subcommands ``dexplore-eval compare|train-replay|envelopes`` are described in
`dexplore.cli.eval_tools` (``dexplore-eval compare --help``). ``--export-references DIR`` writes the
successful rollouts as robot references (``dexplore/data/ROBOT_FORMAT.md``), the strict tracker's
input of Table 1's "DexTrack w/ Ours" row; ``--export-failed`` adds the failed ones.

Every evaluation also reports the vision metrics (`dexplore.eval.vision`: contact ratio and the
vision success) and writes ``table2.md``. A ``dexplore-distill`` run (a vision student) is
evaluated the same way, from its own camera and point cloud, with the goal groups of ``--goal``
(default all); ``--latent-samples K`` plays K prior samples per sequence (different latent eps,
the same start) and reports their spread (``fingertip_spread_cm``) beside the pooled metrics.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from .errors import CliParser

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """Exit status 0, or 2 with one line ``dexplore-eval[ SUBCOMMAND]: error: ...`` for a user error."""
    import sys

    from . import eval_tools
    from .errors import run_cli

    args = sys.argv[1:] if argv is None else list(argv)
    sub = bool(args) and args[0] in eval_tools.SUBCOMMANDS
    prog = f"dexplore-eval {args[0]}" if sub else "dexplore-eval"

    def go() -> int:
        import warp as wp

        wp.config.log_level = wp.LOG_WARNING  # before the compile watcher initializes Warp
        from dexplore.sim.progress import KernelCompileProgress, progress_on_stderr

        with progress_on_stderr(prog), KernelCompileProgress():  # the world build, first compiles
            return eval_tools.main(args) if sub else _main(args)

    return run_cli(prog, go)


def _main(argv: list[str]) -> int:
    """Evaluate the run that ``argv`` (the command line without a sub-command) names."""
    from dexplore.assets import load_hand
    from dexplore.data.corpus import SPLITS, load_run_corpus
    from dexplore.env import resolve_device
    from dexplore.env.hand_points import check_policy_inputs
    from dexplore.eval.run_report import evaluate_noisy_run, evaluate_run
    from dexplore.learn.policy_file import load_policy
    from dexplore.learn.run_folder import resolve_run

    from . import eval_tools

    p = CliParser(prog="dexplore-eval", description=(__doc__ or "").splitlines()[0],
                  epilog="analysis subcommands: dexplore-eval {compare,train-replay,envelopes} --help")
    p.add_argument("run", type=Path, help="run folder (its latest checkpoint) or a checkpoint file")
    p.add_argument("--split", nargs="+", default=["train", "test"], choices=SPLITS, help="splits to evaluate")
    p.add_argument("--corpus", default=None, help="evaluate on another corpus folder")
    p.add_argument("--config", type=Path, default=None,
                   help="the run's train_config.json (default: the one in the run folder; needed for a "
                        "checkpoint file kept outside its run)")
    p.add_argument("--device", default="auto")
    p.add_argument("--max-sequences", type=int, default=0, help="first N sequences of each split (0: all)")
    p.add_argument("--sequences", nargs="+", default=[], metavar="NAME",
                   help="only these sequences, in each split that holds some of them (default: all; a run "
                        "trained with --sequences: those, on its training split)")
    p.add_argument("--out", type=Path, default=None, help="output run folder (default: the run's)")
    p.add_argument("--repeats", type=int, default=1,
                   help="rollouts per sequence (1: the deterministic evaluation); more in one batch, all but "
                        "the first with the palm start moved by up to --perturb")
    p.add_argument("--perturb", type=float, default=0.002,
                   help="radius [m] of the random palm offset of repeats 1.. (default 2 mm)")
    p.add_argument("--sim", nargs="+", default=[], metavar="KEY=VALUE",
                   help="evaluate in other physics: SimConfig fields replacing the run's (e.g. substeps=8 "
                        "friction=0.6); results go to RUN/sim-KEY=VALUE.../ unless --out is given")
    p.add_argument("--seed", type=int, default=0, help="seed of the palm offsets of --repeats and of --noise-std's noise")
    p.add_argument("--tracking", action="store_true",
                   help="also write SPLIT_tracking.json/.txt: fingertip error and hand opening against the human's, "
                        "per phase of the reference and object group")
    p.add_argument("--noise-std", type=float, nargs="+", default=None, metavar="S",
                   help="evaluate with PPO's action noise of std S around the raw mean (one evaluation per S; "
                        "0: the deterministic one); writes SPLIT_noisy.json/.txt only")
    p.add_argument("--noise-learned", action="store_true",
                   help="each S scales the policy's learned per-channel std (1: the training's noise)")
    p.add_argument("--noise-channels", choices=["all", "wrist", "fingers"], default="all",
                   help="action channels that get the noise (wrist: the first 6)")
    p.add_argument("--export-references", type=Path, default=None, metavar="DIR",
                   help="also write every successful evaluation rollout as a robot reference to DIR (the strict "
                        "tracker's 'w/ Ours' references; dexplore/data/ROBOT_FORMAT.md); repeat k > 0 is "
                        "named SEQUENCE-rK")
    p.add_argument("--export-failed", action="store_true",
                   help="with --export-references: the failed rollouts too (their meta says how each ended)")
    p.add_argument("--goal", default="all",
                   help="a student's goal groups: all, none, or a comma list of wrist, fingertips, object")
    p.add_argument("--latent-samples", type=int, default=1, metavar="K",
                   help="a student: play K prior samples per sequence and report their spread")
    a = p.parse_args(argv)
    if a.max_sequences < 0:
        p.error(f"--max-sequences must be >= 0 (0: all), got {a.max_sequences}")
    if len(set(a.sequences)) != len(a.sequences):
        p.error(f"--sequences names each sequence once, got {a.sequences}")
    if a.sequences and a.noise_std is not None:
        p.error("--sequences goes without --noise-std")
    from dexplore.learn.student_actor import student_run

    if student_run(a.run) is not None:
        return _evaluate_student(a, p)
    if a.latent_samples != 1 or a.goal != "all":
        p.error(f"--latent-samples and --goal are for a dexplore-distill student; {a.run} is a dexplore-train run")
    if a.repeats < 1 or a.perturb <= 0:
        p.error(f"--repeats must be >= 1 and --perturb > 0, got {a.repeats} and {a.perturb}")
    if a.export_failed and a.export_references is None:
        p.error("--export-failed goes with --export-references DIR")
    if a.noise_std is not None and (min(a.noise_std) < 0 or a.tracking):
        p.error(f"--noise-std wants values >= 0 (got {a.noise_std}) and goes without --tracking")
    from dexplore.sim import parse_overrides

    overrides = parse_overrides(a.sim)  # a bad item fails here, before anything is built
    if a.export_references is not None:
        from dexplore.data.robot_reference import clear_reference_folder

        clear_reference_folder(a.export_references, replace=False, label="--export-references ",
                               remedy="remove them or give another folder")
    run_dir, ckpt, cfg = resolve_run(a.run, a.config)
    if overrides:  # and a bad value before the policy is loaded
        from dexplore.sim import SimConfigError

        try:
            dataclasses.replace(cfg.sim, **overrides).validate()
        except SimConfigError as e:
            raise SimConfigError(f"--sim {' '.join(a.sim)}: {e}") from None
    out = a.out or (run_dir / ("sim-" + "-".join(f"{k}={v}" for k, v in overrides.items())) if overrides else run_dir)
    if a.corpus:  # another corpus: the run's own sequence names do not apply to it
        cfg = dataclasses.replace(cfg, corpus=a.corpus, references=(), sequences=())
    device = resolve_device(a.device)
    policy, ck = load_policy(ckpt, device)
    hand = load_hand(cfg.env.hand)
    check_policy_inputs(ckpt, ck["model"]["actor.0.weight"].shape[1], hand, cfg.env.horizons,
                        cfg.env.task)  # before the env is built
    if cfg.env.task == "strict":  # the strict tracker's corpus is a folder of robot references
        from dexplore.env.strict import load_robot_corpus

        corpus = load_robot_corpus(cfg.corpus, hand)
    else:
        corpus = load_run_corpus(cfg.corpus, cfg.references)
    perturb = a.perturb if a.repeats > 1 else 0.0
    if a.noise_std is not None:
        noisy_cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, **overrides))
        evaluate_noisy_run(out, eval_tools.policy_module(policy), eval_tools.learned_std(ck), noisy_cfg, hand, corpus,
                           device, a.noise_std, learned=a.noise_learned, channels=a.noise_channels, splits=a.split,
                           max_sequences=a.max_sequences, repeats=a.repeats, perturb=perturb, seed=a.seed)
        return 0
    evaluate_run(out, policy, cfg, hand, corpus, device, splits=a.split, max_sequences=a.max_sequences,
                 repeats=a.repeats, perturb=perturb, sim_overrides=overrides, seed=a.seed, tracking=a.tracking,
                 export_references=a.export_references, source=str(ckpt), export_failed=a.export_failed,
                 names=tuple(a.sequences))
    return 0


def _evaluate_student(a, p) -> int:
    """``dexplore-eval STUDENT_RUN``: the student's rollouts with its own observation."""
    from dexplore.assets import load_hand
    from dexplore.data.corpus import load_run_corpus
    from dexplore.env import resolve_device
    from dexplore.env.student_obs import parse_goals
    from dexplore.eval.run_report import evaluate_run
    from dexplore.learn.student_actor import StudentActor, load_student, resolve_student_run

    if a.latent_samples < 1:
        p.error(f"--latent-samples must be >= 1, got {a.latent_samples}")
    if a.repeats != 1 or a.sim or a.noise_std is not None or a.tracking:
        p.error("a student takes --latent-samples K instead of --repeats, and no --sim, --noise-std or --tracking")
    goals = parse_goals(a.goal)  # a bad group fails here, before anything is built
    run_dir, ckpt, cfg = resolve_student_run(a.run)
    if a.corpus:  # another corpus: the run's own sequence names do not apply to it
        cfg = dataclasses.replace(cfg, corpus=a.corpus, references=(), sequences=())
    device = resolve_device(a.device)
    hand = load_hand(cfg.env.hand)
    student, ck = load_student(ckpt, device, hand=hand.name)
    corpus = load_run_corpus(cfg.corpus, cfg.references)
    actor = StudentActor(student, ck, goals=goals, seed=a.seed, source=ckpt)
    out = a.out or run_dir
    evaluate_run(out, actor, cfg, hand, corpus, device, splits=a.split, max_sequences=a.max_sequences,
                 repeats=a.latent_samples, perturb=0.0, seed=a.seed, method=f"Dexplore (vision, goals {a.goal})",
                 latent_samples=True, names=tuple(a.sequences))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
