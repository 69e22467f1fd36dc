"""dexplore-view: watch rollouts in the browser (viser).

    dexplore-view ROLLOUT.npz|ROLLOUT.usd[a|c]   replay a saved rollout
    dexplore-view --corpus [PATH]                 replay MoCap references, with the robot hand
                                                  placed at the reference palm pose
    dexplore-view RUN_DIR|CHECKPOINT.pt           rollouts of a trained policy (deterministic,
                                                  from frame 0 of chosen sequences)
    dexplore-view STUDENT_RUN [--goal G]          a dexplore-distill student's rollouts (its
                                                  prior, eps fixed per world), with its camera
                                                  and its point cloud
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Sequence

from .errors import CliParser

__all__ = ["checkpoint_source", "corpus_source", "main"]


def _pick(corpus, count: int, names: Sequence[str] = ()):
    from dexplore.viewer.env_recorder import pick_references

    return pick_references(corpus, count, names)


def checkpoint_source(target: Path, worlds: int = 2, frames: int = 150, device: str = "auto",
                      sequences: Sequence[str] = (), config: Path | None = None):
    """A rollout source playing a checkpoint's deterministic policy from frame 0 of
    ``worlds`` sequences of the run's training split (or the ``sequences`` named), one world
    each, for up to ``frames`` control steps (the env built as dexplore-eval builds it; run
    folder and config resolved as in dexplore-eval, ``config`` as its --config). Returns a
    callable -> list of rollouts."""
    import warp as wp

    from dexplore.assets import load_hand
    from dexplore.data.corpus import load_run_corpus
    from dexplore.env import resolve_device
    from dexplore.env.hand_points import check_policy_inputs
    from dexplore.learn.policy_file import load_policy
    from dexplore.learn.run_folder import resolve_run
    from dexplore.viewer.env_recorder import make_eval_env, play_policy

    _, ckpt, cfg = resolve_run(target, config)
    device = resolve_device(device)
    policy, ck = load_policy(ckpt, device)
    hand = load_hand(cfg.env.hand)
    check_policy_inputs(ckpt, ck["model"]["actor.0.weight"].shape[1], hand, cfg.env.horizons,
                        cfg.env.task)  # before the env is built
    corpus = load_run_corpus(cfg.corpus, cfg.references)
    split = corpus if sequences else corpus.split(cfg.split)
    env = make_eval_env(hand, _pick(split if len(split) else corpus, worlds, sequences), cfg.env, cfg.sim, device)

    def source():
        with wp.ScopedDevice(device):
            return play_policy(env, policy, frames)

    return source


def corpus_source(path: str | None, count: int, sequences: Sequence[str] = (), hand_name: str | None = "inspire"):
    """Rollouts of ``--corpus``: the references kinematically (``hand_name`` None), or with
    the robot hand placed at the reference palm pose each frame (``corpus_rollouts``)."""
    from dexplore.data import load_corpus
    from dexplore.viewer.reference import rollout_from_reference

    sub = _pick(load_corpus(path or None), count, sequences)
    if hand_name is None:
        return [rollout_from_reference(r) for r in sub.references]
    from dexplore.assets import load_hand
    from dexplore.env.config import EnvConfig
    from dexplore.sim.config import SimConfig
    from dexplore.viewer.env_recorder import corpus_rollouts, make_eval_env

    env = make_eval_env(load_hand(hand_name), sub, EnvConfig(hand=hand_name), SimConfig(world_count=1), "cpu")
    return corpus_rollouts(env)


def _load_any(path: Path):
    from dexplore.viewer.rollout import load_rollout_npz
    from dexplore.viewer.usd_export import load_rollout_usd

    if path.suffix.lower() in (".usd", ".usda", ".usdc"):
        return [load_rollout_usd(path)]
    return [load_rollout_npz(path)]


def main(argv: list[str] | None = None) -> int:
    from .errors import run_cli

    return run_cli("dexplore-view", lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    p = CliParser(prog="dexplore-view", description=(__doc__ or "").splitlines()[0])
    p.add_argument("target", nargs="?", type=Path,
                   help="a rollout (.npz / .usd*), or a run folder / checkpoint to play live")
    p.add_argument("--corpus", nargs="?", const="", default=None,
                   help="replay references of a corpus (default: the bundled one)")
    p.add_argument("--max-sequences", type=int, default=8, help="--corpus: first N references")
    p.add_argument("--sequences", nargs="+", default=(), help="sequence names to show (corpus or checkpoint)")
    p.add_argument("--hand", default="inspire", help="--corpus: robot hand placed at the palm pose")
    p.add_argument("--no-hand", action="store_true", help="--corpus: the MoCap reference only")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8080, help="port of the page (0: any free port)")
    p.add_argument("--worlds", type=int, default=2, help="checkpoint: worlds to roll out")
    p.add_argument("--frames", type=int, default=150, help="checkpoint: control steps per rollout")
    p.add_argument("--device", default="auto")
    p.add_argument("--config", type=Path, default=None,
                   help="checkpoint: the run's train_config.json (default: the run folder's)")
    p.add_argument("--goal", default="all",
                   help="a student: its goal groups: all, none, or a comma list of wrist, fingertips, object")
    p.add_argument("--seed", type=int, default=0, help="a student: seed of its cameras and eps")
    p.add_argument("--seconds", type=float, default=0.0, help="serve this long then exit (0: until Ctrl-C)")
    a = p.parse_args(argv)
    if not 0 <= a.port <= 65535 or a.max_sequences < 1 or a.worlds < 1 or a.frames < 1 or a.seconds < 0:
        p.error(f"--port must be in 0..65535 (0: any free port), --max-sequences, --worlds and --frames >= 1 and --seconds >= 0, got "
                f"{a.port}, {a.max_sequences}, {a.worlds}, {a.frames} and {a.seconds}")

    from dexplore.viewer.app import RolloutViewer

    source, rollouts = None, []
    if a.corpus is not None:
        rollouts = corpus_source(a.corpus, a.max_sequences, a.sequences, None if a.no_hand else a.hand)
    elif a.target is None:
        p.error("give a rollout file, a run folder / checkpoint, or --corpus")
    elif a.target.suffix.lower() in (".npz", ".usd", ".usda", ".usdc"):  # a missing one is named by its loader
        rollouts = _load_any(a.target)
    else:
        from dexplore.learn.student_actor import student_run

        if student_run(a.target) is not None:
            from dexplore.viewer.student import student_source

            source = student_source(a.target, a.worlds, a.frames, a.device, a.sequences, a.goal, a.seed)
        else:
            if a.goal != "all":
                p.error(f"--goal is for a dexplore-distill student; {a.target} is not one")
            source = checkpoint_source(a.target, a.worlds, a.frames, a.device, a.sequences, a.config)
    viewer = RolloutViewer(host=a.host, port=a.port, source=source)
    if rollouts:
        viewer.add_rollouts(rollouts)
    print(f"dexplore-view: serving {len(viewer.rollouts)} rollout(s) at {viewer.url}", flush=True)
    try:
        end = time.monotonic() + a.seconds if a.seconds > 0 else float("inf")
        while time.monotonic() < end:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
