"""``dexplore-train``: train a tracking policy with PPO + RSE, checkpoint, evaluate.

Examples::

    dexplore-train --preset quickstart                 # a few minutes on a CPU
    dexplore-train --hand allegro --world-count 4096   # GPU scale
    dexplore-train --no-rse --run-dir runs/norse       # the paper's ablation
    dexplore-train --resume runs/norse                 # continue a run (e.g. after a kill)
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path

__all__ = ["main", "run_training", "parse_args", "make_env"]


def _split_preset(argv: list[str]) -> tuple[str | None, list[str]]:
    rest, preset, i = [], None, 0
    while i < len(argv):
        a = argv[i]
        if a == "--preset" and i + 1 < len(argv):
            preset, i = argv[i + 1], i + 2
            continue
        if a.startswith("--preset="):
            preset, i = a.split("=", 1)[1], i + 1
            continue
        rest.append(a)
        i += 1
    return preset, rest


def parse_args(argv: list[str] | None = None):
    import tyro

    from dexplore.learn.train_config import TrainConfig, _flag, flags_given, load_preset, preset_names
    from dexplore.sim.config import SET_BY_CALLER

    argv = sys.argv[1:] if argv is None else list(argv)
    preset, rest = _split_preset(argv)
    base = load_preset(preset) if preset else TrainConfig()
    desc = (__doc__ or "") + f"\nPresets (--preset NAME): {', '.join(preset_names())}."
    cfg = tyro.cli(TrainConfig, prog="dexplore-train", default=base, args=rest, description=desc)
    named = flags_given(rest)
    taken = [f"{_flag(('sim', k))} (use {_flag(('env', k))})" for k in SET_BY_CALLER if ("sim", k) in named]
    if taken:  # the world is built from the task's values, so these would be silently ignored
        from dexplore.learn.errors import LearnConfigError

        raise LearnConfigError(f"{', '.join(taken)}: the world takes its world count, device and seed from the task "
                               f"flags")
    return cfg, preset


def sequences_phrase(used: int, available: int, split: str, named: tuple[str, ...] = ()) -> str:
    """The run's first line names how many of the split's sequences it trains on, and says why
    when some are left out: ``--sequences`` (``named``) or ``--max-sequences`` (set by a preset,
    e.g. quickstart's 4)."""
    if used >= available:
        return f"{used} {split} sequences"
    if named:
        shown = ", ".join(named[:4]) + (", ..." if len(named) > 4 else "")
        return f"{used} of {available} {split} sequences (--sequences {shown})"
    return f"{used} of {available} {split} sequences (--max-sequences {used}; 0 takes all)"


def make_env(cfg, corpus, hand, rank: int = 0, world_size: int = 1):
    """The training env. In a distributed run each rank gets world_count / world_size worlds
    dealt over its share of the sequences (every rank keeps the whole reference bank, so the
    RSE scope arrays line up and their counters can be summed across ranks)."""
    import numpy as np

    from dexplore.env import DexploreEnv

    if world_size == 1:
        return DexploreEnv(hand, corpus, cfg.env, cfg.sim)
    n = max(1, cfg.env.world_count // world_size)
    share = np.arange(len(corpus))[rank::world_size]
    if share.size == 0:
        share = np.arange(len(corpus))
    order = np.random.default_rng(cfg.env.seed).permutation(share)
    env_cfg = dataclasses.replace(cfg.env, world_count=n)
    return DexploreEnv(hand, corpus, env_cfg, cfg.sim, world_sequences=order[np.arange(n) % len(order)])


def _versions() -> dict:
    import importlib.metadata as md

    from dexplore import __version__

    out = {"python": platform.python_version()}
    for pkg in ("dexplore", "warp-lang", "newton", "mujoco", "mujoco-warp", "torch", "numpy", "trimesh", "coacd"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = None
    if out["dexplore"] is None:  # run from a source tree on PYTHONPATH, not installed
        out["dexplore"] = __version__
    return out


def source_revision(path: Path | None = None) -> dict | None:
    """The git commit of the checkout the package runs from (``path``: default this file's
    folder) and whether its tracked files differ from it; None outside a git checkout or
    without git (an installed wheel, a copied tree)."""
    import subprocess

    where = str(path or Path(__file__).resolve().parent)
    try:
        run = lambda *a: subprocess.run(["git", "-C", where, *a], capture_output=True, text=True, timeout=10)
        head = run("rev-parse", "HEAD")
        if head.returncode != 0:
            return None
        dirty = run("status", "--porcelain", "--untracked-files=no")
        return {"commit": head.stdout.strip(), "dirty": bool(dirty.stdout.strip()) if dirty.returncode == 0 else None}
    except (OSError, subprocess.SubprocessError):
        return None


def _write_config(path: Path, cfg) -> None:
    """The run's resolved config, written atomically (what --resume and dexplore-eval read)."""
    from dexplore.learn.checkpoint import atomic_write
    from dexplore.learn.train_config import config_to_json

    atomic_write(path, lambda f: f.write(config_to_json(cfg).encode()))


def _write_provenance(run_dir: Path, cfg, corpus, device: str, preset: str | None) -> None:
    from dexplore.learn.checkpoint import atomic_write

    _write_config(run_dir / "train_config.json", cfg)
    import warp as wp

    prov = {"command": sys.argv, "preset": preset, "corpus_hash": corpus.content_hash(),
            "corpus_sequences": list(corpus.names), "device": device,
            "device_name": wp.get_device(device).name, "versions": _versions(),
            "source": source_revision(),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "host": platform.node()}
    atomic_write(run_dir / "provenance.json", lambda f: f.write(json.dumps(prov, indent=2).encode()))


def task_phrase(env_cfg) -> str:
    """What the run's first line says of its task: RSE on or off, or the strict tracker, whose
    env turns RSE off whatever --rse says (``dexplore.env.strict.strict_env_config``)."""
    if env_cfg.task == "strict":
        return "strict tracker (fixed envelopes, no RSE)"
    return f"RSE {'on' if env_cfg.rse else 'off'}"


def absolute_inputs(cfg):
    """``cfg`` with its hand spec file, corpus folder and reference files as absolute paths, so
    that the run's train_config.json loads them from any working directory (dexplore-eval,
    dexplore-distill, --resume); a bundled hand's name stays a name."""
    from dexplore.assets.hands import hand_names

    hand = cfg.env.hand
    if str(hand) not in hand_names() and Path(hand).exists():  # else load_hand names it as given
        hand = str(Path(hand).resolve())
    corpus = str(Path(cfg.corpus).resolve()) if cfg.corpus else cfg.corpus
    references = tuple(str(Path(r).resolve()) for r in cfg.references)
    return dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, hand=hand), corpus=corpus, references=references)


def run_training(cfg, preset: str | None = None, argv: list[str] | None = None) -> Path:
    """Train (or with ``cfg.resume``, continue) a run; ``argv``, the command line ``cfg`` was
    parsed from, tells a resume which flags were given (see ``train_config.resume_config``)."""
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from dexplore.assets import load_hand
    from dexplore.data.corpus import load_run_corpus
    from dexplore.env import resolve_device
    from dexplore.learn import OnPolicyRunner
    from dexplore.learn import distributed
    from dexplore.learn.errors import RunFolderError
    from dexplore.learn.train_config import config_from_json, load_preset, resume_config

    if cfg.resume is not None:
        saved = Path(cfg.resume) / "train_config.json"
        if not saved.is_file():
            raise RunFolderError(f"{saved} not found: not a run folder")
        if cfg.overwrite:
            raise RunFolderError(f"--resume {cfg.resume} continues that run and --overwrite would delete it (give one "
                                 f"of the two)")
        if cfg.run_dir is not None and Path(cfg.run_dir).resolve() != saved.parent.resolve():
            raise RunFolderError(f"--resume {cfg.resume} continues that run in its own folder; --run-dir "
                                 f"{cfg.run_dir} names another (give one of the two)")
        saved_cfg = config_from_json(saved.read_text(), str(saved))
        plan = resume_config(saved_cfg, cfg, str(saved), preset, load_preset(preset) if preset else None, argv)
        cfg = dataclasses.replace(plan, resume=Path(saved.parent), run_dir=Path(saved.parent))
    if cfg.resume is None:
        cfg = absolute_inputs(cfg)
    device = resolve_device(cfg.env.device)
    distributed.init_from_env(device)
    rank = distributed.rank()
    if device.startswith("cuda") and distributed.world_size() > 1:
        device = f"cuda:{int(os.environ.get('LOCAL_RANK', rank))}"
    env_cfg = dataclasses.replace(cfg.env, device=device, seed=cfg.env.seed + 1000 * rank)
    cfg = dataclasses.replace(cfg, env=env_cfg).validate()
    run_dir = cfg.run_dir or Path("runs") / f"{Path(str(cfg.env.hand)).stem}-{'rse' if cfg.env.rse else 'norse'}-seed{cfg.env.seed}"
    run_dir = Path(run_dir)
    hand = load_hand(cfg.env.hand)
    per_action, num_actions = cfg.ppo.init_noise_std_per_action, 6 + hand.num_actuated  # dexplore.sim.control
    if per_action and len(per_action) != num_actions:  # checked before the env is built
        from dexplore.learn.errors import LearnConfigError

        raise LearnConfigError(f"--ppo.init-noise-std-per-action has {len(per_action)} entries; {hand.name} has "
                               f"{num_actions} actions (6 wrist, then {hand.num_actuated} actuated finger joints)")
    if cfg.env.task == "strict":  # the strict tracker's corpus is a folder of robot references
        from dexplore.env.strict import load_robot_corpus

        corpus = load_robot_corpus(cfg.corpus, hand)
    else:
        corpus = load_run_corpus(cfg.corpus, cfg.references)
    train = corpus.subset(cfg.split, cfg.max_sequences, cfg.sequences)
    available = len(corpus.split(cfg.split))
    from dexplore.learn.run_folder import claim_run_folder

    if cfg.resume is None:  # refused after the inputs are checked; with --overwrite deleted once the env is built
        claim_run_folder(run_dir, cfg.overwrite, "dexplore-train", delete=False)
        # every rank checks the folder before rank 0 writes into it (else a later rank finds
        # the fresh run's own files and refuses it)
        distributed.barrier()
    if rank == 0:
        print(f"dexplore-train: {hand.name}, {sequences_phrase(len(train), available, cfg.split, cfg.sequences)}, {cfg.env.world_count} worlds on {device} "
              f"({wp.get_device(device).name}), {task_phrase(cfg.env)} -> {run_dir}", flush=True)
    t0 = time.time()
    # built before the folder is touched: an input refused only here (a user mesh, say) leaves
    # no new run behind, and an --overwrite leaves the previous run where it was
    env = make_env(cfg, train, hand, rank, distributed.world_size())
    if rank == 0:
        run_dir.mkdir(parents=True, exist_ok=True)
        if cfg.resume is None:
            claim_run_folder(run_dir, cfg.overwrite, "dexplore-train")
            _write_provenance(run_dir, cfg, train, device, preset)
        elif plan != saved_cfg:  # the run's plan is now the resumed one: a later plain --resume goes on with it
            _write_config(saved, plan)
        print(f"dexplore-train: env built in {time.time() - t0:.1f} s (obs {env.num_obs}, actions {env.num_actions})",
              flush=True)
    runner_cfg = dataclasses.replace(cfg.runner, seed=cfg.env.seed, reset_env_on_resume=True)
    runner = OnPolicyRunner(env, cfg.ppo, run_dir, runner_cfg)
    if cfg.resume is not None:
        it = runner.resume()
        if rank == 0:
            print(f"dexplore-train: resumed at iteration {it}", flush=True)
            if it >= cfg.iterations:
                print(f"dexplore-train: iteration {it} is at or past the run's total of {cfg.iterations}, so there "
                      f"is nothing to train (--iterations N sets a larger total)", flush=True)
    viewer = None
    if cfg.viewer and rank == 0:
        from dexplore.viewer import LiveViewer

        viewer = LiveViewer(env, port=cfg.viewer_port, worlds=min(cfg.viewer_worlds, env.num_envs))
        runner.add_step_hook(viewer.on_step)
        print(f"dexplore-train: viewer at {viewer.url} (worlds {viewer.worlds}, every {viewer.every}th step)",
              flush=True)
    try:
        runner.learn(num_iterations=cfg.iterations, time_budget_s=cfg.time_budget_s)
    finally:
        runner.close()
        if viewer is not None:
            viewer.close()
    if cfg.evaluate and rank == 0:
        from dexplore.eval.run_report import evaluate_run

        evaluate_run(run_dir, runner.inference_policy(), cfg, hand, corpus, device)
    distributed.barrier()
    return run_dir


def main(argv: list[str] | None = None) -> int:
    from .errors import run_cli

    def go() -> int:
        args = sys.argv[1:] if argv is None else list(argv)
        speaks = int(os.environ.get("RANK", "0")) == 0  # under torchrun one rank reports progress
        if speaks and not {"-h", "--help"} & set(args):  # the imports take tens of seconds
            print("dexplore-train: loading Warp, Newton and torch...", file=sys.stderr, flush=True)
        cfg, preset = parse_args(args)
        from dexplore.sim.progress import KernelCompileProgress, progress_on_stderr

        try:
            with progress_on_stderr("dexplore-train", enabled=speaks), KernelCompileProgress():
                run_training(cfg, preset, args)
        finally:
            from dexplore.learn import distributed

            distributed.shutdown()  # under torchrun: leave the group before the interpreter exits
        return 0

    return run_cli("dexplore-train", go)


if __name__ == "__main__":
    raise SystemExit(main())
