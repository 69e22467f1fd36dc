"""dexplore-view: watch rollouts in the browser (viser).

    dexplore-view ROLLOUT.npz|ROLLOUT.usd[a|c]   replay a saved rollout
    dexplore-view --corpus [PATH]                 replay MoCap references kinematically
    dexplore-view RUN_DIR|CHECKPOINT.pt           live rollouts of a trained policy
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

__all__ = ["checkpoint_source", "main"]


def checkpoint_source(target: Path, worlds: int = 2, frames: int = 150, device: str = "auto"):
    """A rollout source running a checkpoint's policy in ``worlds`` worlds for ``frames``
    control steps each call (resolution of the run folder and config as in dexplore-eval)."""
    import dataclasses

    import torch
    from dexplore_kernels import REWARD_TERMS

    from dexplore.assets import load_hand
    from dexplore.cli.evaluate import load_policy
    from dexplore.cli.train import _load_corpus
    from dexplore.cli.train_config import config_from_json
    from dexplore.env import resolve_device
    from dexplore.env.task import DexploreEnv
    from dexplore.learn.checkpoint import latest_checkpoint
    from dexplore.viewer.recorder import RolloutRecorder

    run_dir = target if target.is_dir() else target.parent.parent
    ckpt = latest_checkpoint(target / "checkpoints") if target.is_dir() else target
    cfg_path = run_dir / "train_config.json"
    if ckpt is None or not Path(ckpt).is_file():
        raise SystemExit(f"dexplore-view: no checkpoint found at {target}")
    if not cfg_path.is_file():
        raise SystemExit(f"dexplore-view: {cfg_path} not found (needed for the task settings)")
    cfg = config_from_json(cfg_path.read_text(), str(cfg_path))
    device = resolve_device(device)
    policy, _ = load_policy(Path(ckpt), device)
    hand = load_hand(cfg.env.hand)
    corpus = _load_corpus(cfg)
    env = DexploreEnv(hand, corpus, dataclasses.replace(cfg.env, device=device, world_count=worlds), cfg.sim)
    names = [r.name for r in corpus.references]

    def source():
        obs = env.reset()
        ids = list(range(worlds))
        seqs = env.seq.numpy()
        rec = RolloutRecorder(env.world, ids, hand_name=hand.name,
                              sequence_names=[names[s] for s in seqs[ids]])
        with torch.no_grad():
            for _ in range(frames):
                obs = env.step(policy(obs))[0]
                rec.record(reward_terms=env.reward_terms, scope_envelopes=None)
        return rec.rollouts(reward_names=REWARD_TERMS)

    return source


def _load_any(path: Path):
    from dexplore.viewer.rollout import load_rollout_npz
    from dexplore.viewer.usd_export import load_rollout_usd

    if path.suffix.lower() in (".usd", ".usda", ".usdc"):
        return [load_rollout_usd(path)]
    return [load_rollout_npz(path)]


def main(argv: list[str] | None = None) -> int:
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    p = argparse.ArgumentParser(prog="dexplore-view", description=(__doc__ or "").splitlines()[0])
    p.add_argument("target", nargs="?", type=Path,
                   help="a rollout (.npz / .usd*), or a run folder / checkpoint to play live")
    p.add_argument("--corpus", nargs="?", const="", default=None,
                   help="replay references of a corpus (default: the bundled one)")
    p.add_argument("--max-sequences", type=int, default=20, help="--corpus: first N references")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8080)
    p.add_argument("--worlds", type=int, default=2, help="checkpoint: worlds to roll out")
    p.add_argument("--frames", type=int, default=150, help="checkpoint: control steps per rollout")
    p.add_argument("--device", default="auto")
    p.add_argument("--seconds", type=float, default=0.0, help="serve this long then exit (0: until Ctrl-C)")
    a = p.parse_args(argv)

    from dexplore.viewer.app import RolloutViewer

    source, rollouts = None, []
    if a.corpus is not None:
        from dexplore.data import load_corpus
        from dexplore.viewer.reference import rollout_from_reference

        corpus = load_corpus(a.corpus or None)
        rollouts = [rollout_from_reference(r) for r in corpus.references[: a.max_sequences]]
    elif a.target is None:
        p.error("give a rollout file, a run folder / checkpoint, or --corpus")
    elif a.target.is_file() and a.target.suffix.lower() in (".npz", ".usd", ".usda", ".usdc"):
        rollouts = _load_any(a.target)
    else:
        source = checkpoint_source(a.target, a.worlds, a.frames, a.device)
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
