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
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json
from pathlib import Path

__all__ = ["evaluate_run", "export_policy", "load_policy", "main", "resolve_run"]


def resolve_run(target: Path, prog: str, config: Path | None = None):
    """A run folder (its latest checkpoint) or a checkpoint file -> (run folder, checkpoint
    path, the run's TrainConfig); exits with ``prog: ...`` when either is missing. The task
    settings come from the run's ``train_config.json`` (RUN/ for a folder, the folder above
    ``checkpoints/`` for a file), or from ``config`` when given: a checkpoint kept outside its
    run (a policy file from ``export_policy``) needs it, since checkpoints hold the learner's
    configs only."""
    from dexplore.learn.checkpoint import latest_checkpoint

    from .train_config import config_from_json

    target = Path(target)
    run_dir = target if target.is_dir() else target.parent.parent
    ckpt = latest_checkpoint(target / "checkpoints") if target.is_dir() else target
    if ckpt is None or not Path(ckpt).is_file():
        raise SystemExit(f"{prog}: no checkpoint found at {target}")
    if config is not None:
        cfg_path = Path(config)
        if not cfg_path.is_file():
            raise SystemExit(f"{prog}: --config {cfg_path}: no such file")
    else:
        cfg_path = run_dir / "train_config.json"
        if not cfg_path.is_file():
            where = ("" if target.is_dir() or target.parent.name == "checkpoints"
                     else f"{target} is not in a run folder (RUN/checkpoints/NAME.pt): ")
            raise SystemExit(f"{prog}: {where}{cfg_path.resolve()} not found (the run's task settings); "
                             f"pass --config RUN/train_config.json")
    cfg = config_from_json(cfg_path.read_text(), str(cfg_path))
    try:  # a hand-written or damaged file fails here, before anything is built
        cfg.validate()
    except ValueError as e:
        raise SystemExit(f"{prog}: {cfg_path}: {e}") from None
    return run_dir, Path(ckpt), cfg


def load_policy(checkpoint: Path, device: str):
    """The deterministic policy (raw obs -> action) stored in a checkpoint, a full training
    checkpoint or a policy-only file written by :func:`export_policy`."""
    import torch

    from dexplore.learn import (
        ActorCritic,
        CheckpointError,
        EmpiricalNormalizer,
        InferencePolicy,
        load_checkpoint,
    )

    ck = load_checkpoint(checkpoint, map_location=device)
    try:
        ppo = ck["config"]["ppo"]
        sd = ck["model"]
        num_obs, num_actions = sd["actor.0.weight"].shape[1], sd["log_std"].shape[0]
        ac = ActorCritic(num_obs, num_actions, ppo["actor_hidden_dims"], ppo["critic_hidden_dims"], ppo["activation"])
        norm = EmpiricalNormalizer(num_obs, enabled=ppo["normalize_observations"])
    except (KeyError, TypeError, IndexError, AttributeError) as e:
        raise CheckpointError(f"{checkpoint}: not a dexplore training or policy checkpoint "
                              f"({type(e).__name__}: {e})") from None
    try:  # a policy-only file has no critic: its missing keys are checked below
        missing, unexpected = ac.load_state_dict(sd, strict=not ck.get("policy_only"))
    except RuntimeError as e:  # missing / unexpected keys, or tensors of other shapes
        raise CheckpointError(f"{checkpoint}: its weights do not match its network config "
                              f"({' '.join(str(e).split())[:300]})") from None
    if unexpected or any(not k.startswith("critic.") for k in missing):
        raise CheckpointError(f"{checkpoint}: policy-only file does not match its network "
                              f"(missing {[k for k in missing if not k.startswith('critic.')]}, "
                              f"unexpected {list(unexpected)})")
    try:
        norm.load_state_dict(ck["normalizer"])
    except (KeyError, RuntimeError) as e:  # normalizer of another size than the actor's input
        raise CheckpointError(f"{checkpoint}: its observation normalizer does not fit its actor "
                              f"({num_obs} observations; {type(e).__name__}: {' '.join(str(e).split())[:300]})") from None
    policy = InferencePolicy(norm, ac).to(device).eval()
    return torch.no_grad()(policy), ck


def export_policy(checkpoint: Path, out: Path) -> Path:
    """Write the policy of a training checkpoint alone (actor, action std, observation
    normalizer, configs, iteration; no critic, optimizer or RNG state) to ``out``, atomically.
    ``load_policy`` and so ``dexplore-eval`` read it like a checkpoint: put it at
    ``RUN/checkpoints/<name>.pt`` beside the run's ``train_config.json``, or keep that file with it
    and pass it as ``--config``. The paper's 1024-wide
    actor is ~13 MB in fp32, half of actor plus critic."""
    from dexplore.learn import load_checkpoint, save_checkpoint

    ck = load_checkpoint(checkpoint)
    model = {k: v for k, v in ck["model"].items() if not k.startswith("critic.")}
    payload = {"format_version": ck.get("format_version", 1), "policy_only": True, "iteration": ck.get("iteration"),
               "model": model, "normalizer": ck["normalizer"], "config": ck["config"]}
    return save_checkpoint(out, payload)


def evaluate_run(run_dir: Path, policy, cfg, hand, corpus, device: str, splits=None, max_sequences=None,
                 repeats: int = 1, perturb: float = 0.0, sim_overrides: dict | None = None) -> dict:
    """Evaluate ``policy`` on the splits of ``corpus``; writes RUN/eval/. Returns the summary.
    ``repeats`` / ``perturb``: see `dexplore.eval.rollout.evaluate`. ``sim_overrides``:
    `SimConfig` fields that replace the run's (validated here), recorded in the summary."""
    from dexplore.eval.rollout import evaluate, table1_markdown, write_eval

    from .train import _subset

    out = Path(run_dir) / "eval"
    splits = splits or cfg.eval_splits
    max_sequences = cfg.eval_max_sequences if max_sequences is None else max_sequences
    env_cfg = dataclasses.replace(cfg.env, device=device)
    sim_cfg = dataclasses.replace(cfg.sim, **(sim_overrides or {})).validate()
    summary = {"hand": hand.name, "rse": cfg.env.rse, "splits": {}}
    if sim_overrides:
        summary["sim_overrides"] = dict(sim_overrides)
        print("dexplore-eval: physics changed from the run's: "
              + ", ".join(f"{k} {getattr(cfg.sim, k)} -> {v}" for k, v in sim_overrides.items()), flush=True)
    for split in splits:
        try:
            sub = _subset(corpus, split, max_sequences)
        except SystemExit as e:
            print(f"dexplore-eval: skipped {split}: {e}")
            continue
        result = evaluate(policy, hand, sub, env_cfg, sim_cfg, repeats=repeats, perturb=perturb)
        write_eval(out, split, result)
        summary["splits"][split] = result["overall"]
        o = result["overall"]
        spread = (f" (+- {o['success_rate_sem']:.1f} standard error over {o['repeats']} rollouts each, palm moved "
                  f"up to {1000 * o['perturb_m']:.0f} mm)" if repeats > 1 else "")
        print(f"dexplore-eval: {split}: success {o['success_rate']:.1f}%{spread} over {o['sequences']} sequences, "
              f"T_err {o['T_err_all']:.2f} cm, R_err {o['R_err_all']:.3f} rad, E_finger {o['E_finger_all']:.2f} cm",
              flush=True)
        ended = collections.Counter(r["ended_by"] for r in result["sequences"] if not r["success"])
        if ended:
            print(f"dexplore-eval: {split}: failed rollouts ended by "
                  + ", ".join(f"{k} {v}" for k, v in ended.most_common()), flush=True)
    method = "Dexplore" if cfg.env.rse else "Dexplore (w/o RSE)"
    if sim_overrides:
        method += " [sim " + ", ".join(f"{k}={v}" for k, v in sim_overrides.items()) + "]"
    (out / "table1.md").write_text(table1_markdown(summary["splits"], hand.name, method) + "\n")
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def main(argv: list[str] | None = None) -> int:
    from .errors import run_cli

    return run_cli("dexplore-eval", lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from dexplore.assets import load_hand
    from dexplore.env import resolve_device
    from dexplore.env.hand_points import check_policy_inputs

    from .train import _load_corpus

    p = argparse.ArgumentParser(prog="dexplore-eval", description=(__doc__ or "").splitlines()[0])
    p.add_argument("run", type=Path, help="run folder (its latest checkpoint) or a checkpoint file")
    p.add_argument("--split", nargs="+", default=["train", "test"], help="splits to evaluate")
    p.add_argument("--corpus", default=None, help="evaluate on another corpus folder")
    p.add_argument("--config", type=Path, default=None,
                   help="the run's train_config.json (default: the one in the run folder; needed for a "
                        "checkpoint file kept outside its run)")
    p.add_argument("--device", default="auto")
    p.add_argument("--max-sequences", type=int, default=0, help="first N sequences of each split (0: all)")
    p.add_argument("--out", type=Path, default=None, help="output run folder (default: the run's)")
    p.add_argument("--repeats", type=int, default=1,
                   help="rollouts per sequence (1: the deterministic evaluation); more in one batch, all but "
                        "the first with the palm start moved by up to --perturb")
    p.add_argument("--perturb", type=float, default=0.002,
                   help="radius [m] of the random palm offset of repeats 1.. (default 2 mm)")
    p.add_argument("--sim", nargs="+", default=[], metavar="KEY=VALUE",
                   help="evaluate in other physics: SimConfig fields replacing the run's (e.g. substeps=8 "
                        "friction=0.6); results go to RUN/sim-KEY=VALUE.../ unless --out is given")
    a = p.parse_args(argv)
    if a.repeats < 1 or a.perturb <= 0:
        p.error(f"--repeats must be >= 1 and --perturb > 0, got {a.repeats} and {a.perturb}")
    from dexplore.sim import parse_overrides

    overrides = parse_overrides(a.sim)  # a bad item fails here, before anything is built
    run_dir, ckpt, cfg = resolve_run(a.run, "dexplore-eval", a.config)
    if overrides:  # and a bad value before the policy is loaded
        from dexplore.sim import SimConfigError

        try:
            dataclasses.replace(cfg.sim, **overrides).validate()
        except SimConfigError as e:
            raise SimConfigError(f"--sim {' '.join(a.sim)}: {e}") from None
    out = a.out or (run_dir / ("sim-" + "-".join(f"{k}={v}" for k, v in overrides.items())) if overrides else run_dir)
    if a.corpus:
        cfg = dataclasses.replace(cfg, corpus=a.corpus, references=())
    device = resolve_device(a.device)
    policy, ck = load_policy(ckpt, device)
    hand = load_hand(cfg.env.hand)
    check_policy_inputs(ckpt, ck["model"]["actor.0.weight"].shape[1], hand, cfg.env.horizons)  # before the env is built
    evaluate_run(out, policy, cfg, hand, _load_corpus(cfg), device,
                 splits=a.split, max_sequences=a.max_sequences, repeats=a.repeats,
                 perturb=a.perturb if a.repeats > 1 else 0.0, sim_overrides=overrides)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
