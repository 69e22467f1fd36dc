"""``dexplore-view STUDENT_RUN``'s rollout source: a dexplore-distill student played as
dexplore-eval plays it, its camera and point cloud recorded with every frame
(:func:`dexplore.viewer.env_recorder.play_student`)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

__all__ = ["student_source"]


def student_source(target: Path, worlds: int = 2, frames: int = 150, device: str = "auto",
                   sequences: Sequence[str] = (), goal: str = "all", seed: int = 0):
    """A rollout source playing a dexplore-distill student (``target``: its run folder or a
    checkpoint in one) from frame 0 of ``worlds`` sequences of its task's training split (or
    the ``sequences`` named), one world each, for up to ``frames`` control steps, with the goal
    groups of ``goal`` (as dexplore-eval's ``--goal``) and its camera and cloud recorded.
    ``seed`` draws the cameras and eps as dexplore-eval's ``--seed``; a missing run or task
    file raises as `resolve_student_run` does, naming it. Each call replays the same rollouts.
    Returns a callable -> list of rollouts."""
    import warp as wp

    from dexplore.assets import load_hand
    from dexplore.data.corpus import load_run_corpus
    from dexplore.env import resolve_device
    from dexplore.env.student_obs import parse_goals
    from dexplore.learn.student_actor import StudentActor, load_student, resolve_student_run
    from dexplore.viewer.env_recorder import make_eval_env, pick_references, play_student

    goals = parse_goals(goal)  # a bad group fails here, before anything is built
    _, ckpt, cfg = resolve_student_run(target)
    device = resolve_device(device)
    hand = load_hand(cfg.env.hand)
    student, ck = load_student(ckpt, device, hand=hand.name)
    corpus = load_run_corpus(cfg.corpus, cfg.references)
    split = corpus if sequences else corpus.split(cfg.split)
    env = make_eval_env(hand, pick_references(split if len(split) else corpus, worlds, sequences), cfg.env, cfg.sim, device)
    actor = StudentActor(student, ck, goals=goals, seed=seed, source=ckpt)

    def source():
        with wp.ScopedDevice(device):
            return play_student(env, actor, frames)

    return source
