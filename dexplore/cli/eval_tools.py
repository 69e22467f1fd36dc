"""The analysis subcommands of ``dexplore-eval`` (``dexplore-eval compare|train-replay|envelopes ...``).

- ``compare RUN_OR_CSV ...``: several policies' evaluations side by side, one row per sequence
  (successes / rollouts, the phase most failures stop in), their totals, the best of them per
  sequence and each one's failure phases; reads ``RUN/eval/<split>.csv`` (or the CSV given),
  writes ``compare_<split>.json`` / ``.txt`` into ``--out`` (default: the first one's eval folder).
- ``train-replay RUN``: the run's policy plays the training env, its RSE state loaded from the
  checkpoint, with training's sampled actions (``--mean``: the mean action), and counts training's
  success rates; writes ``RUN/eval/train_replay.json`` / ``.txt``.
- ``envelopes RUN ...``: the RSE envelopes at the end of each run, by object group and reference
  phase; writes ``RUN/eval/envelopes.json`` / ``.txt``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from .errors import CliParser

__all__ = ["SUBCOMMANDS", "learned_std", "main", "policy_module"]

SUBCOMMANDS = ("compare", "train-replay", "envelopes")


def _corpus_phases(corpus_dir: str | None) -> dict:
    from dexplore.data.corpus import load_corpus
    from dexplore.eval.phases import corpus_phases

    return corpus_phases(load_corpus(corpus_dir))


def _compare(argv: list[str]) -> int:
    from dexplore.eval.per_sequence import compare, format_per_sequence, read_sequence_table, write_compare

    p = CliParser(prog="dexplore-eval compare", description=(
        "several policies side by side, one row per sequence, from their dexplore-eval tables"))
    p.add_argument("tables", nargs="+", type=Path, help="run folders (their eval/SPLIT.csv) or per-sequence CSVs")
    p.add_argument("--split", default="train", help="the split whose tables a run folder gives (default train)")
    p.add_argument("--labels", nargs="+", default=None, help="column labels (default: the run folders' names)")
    p.add_argument("--corpus", default=None, help="corpus folder the tables were evaluated on (default: the bundled one)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: the first table's folder)")
    a = p.parse_args(argv)
    paths = [t / "eval" / f"{a.split}.csv" if t.is_dir() else t for t in a.tables]
    labels = a.labels or [t.name if t.is_dir() else (t.parent.parent.name if t.parent.name == "eval" else t.parent.name)
                          for t in a.tables]
    if len(labels) != len(paths):
        p.error(f"{len(labels)} labels for {len(paths)} tables")
    if len(set(labels)) != len(labels):
        p.error(f"column labels must differ (got {labels}); pass --labels")
    phases = _corpus_phases(a.corpus)
    tables = {lab: read_sequence_table(path, phases) for lab, path in zip(labels, paths)}
    result = compare(tables, phases)
    print(format_per_sequence(result))
    js, _ = write_compare(a.out or paths[0].parent, f"compare_{a.split}", result)
    print(f"dexplore-eval compare: wrote {js} and its .txt", flush=True)
    return 0


def policy_module(policy):
    """The `InferencePolicy` module under ``load_policy``'s no_grad wrapper (for its raw mean)."""
    return getattr(policy, "__wrapped__", policy)


def learned_std(ck: dict):
    """The action std (A,) of a checkpoint's policy, on the CPU."""
    import torch

    return torch.exp(ck["model"]["log_std"].float().cpu())


def _train_replay(argv: list[str]) -> int:
    from dexplore.assets import load_hand
    from dexplore.env import resolve_device
    from dexplore.eval.noisy import SampledPolicy
    from dexplore.eval.train_replay import (
        format_train_replay,
        replay_training_env,
        training_env,
        training_env_state,
        write_train_replay,
    )

    from dexplore.data.corpus import load_run_corpus
    from dexplore.learn.policy_file import load_policy
    from dexplore.learn.run_folder import resolve_run

    p = CliParser(prog="dexplore-eval train-replay", description=(
        "the policy plays the training env (its RSE state from the checkpoint) and counts training's success"))
    p.add_argument("run", type=Path, help="run folder (its latest checkpoint) or a full training checkpoint")
    p.add_argument("--config", type=Path, default=None, help="the run's train_config.json (see dexplore-eval --help)")
    p.add_argument("--worlds", type=int, default=0, help="worlds of the env (default 0: the run's world count)")
    p.add_argument("--steps", type=int, default=400, help="control steps to play (default 400)")
    p.add_argument("--seed", type=int, default=0, help="seed of the env and the action noise")
    p.add_argument("--mean", action="store_true", help="play the mean action (default: sampled as in training)")
    p.add_argument("--no-randomize", action="store_true", help="nominal material, as evaluation plays it")
    p.add_argument("--device", default="auto")
    p.add_argument("--out", type=Path, default=None, help="output run folder (default: the run's)")
    a = p.parse_args(argv)
    if a.worlds < 0 or a.steps < 1:
        p.error(f"--worlds must be >= 0 and --steps >= 1, got {a.worlds} and {a.steps}")
    run_dir, ckpt, cfg = resolve_run(a.run, a.config)
    device = resolve_device(a.device)
    policy, ck = load_policy(ckpt, device)
    state = training_env_state(ck, ckpt)  # a policy-only file fails here, before the env is built
    std = learned_std(ck)
    env_cfg = dataclasses.replace(cfg.env, device=device, world_count=a.worlds or cfg.env.world_count, seed=a.seed)
    sim_cfg = dataclasses.replace(cfg.sim, randomize=cfg.sim.randomize and not a.no_randomize)
    print(f"dexplore-eval train-replay: building the training env ({env_cfg.world_count} worlds)", flush=True)
    corpus = load_run_corpus(cfg.corpus, cfg.references).subset(cfg.split, cfg.max_sequences, cfg.sequences)
    env = training_env(load_hand(cfg.env.hand), corpus, env_cfg, sim_cfg, state)
    sampled = SampledPolicy(policy_module(policy), 0.0 * std if a.mean else std, a.seed)
    res = {"checkpoint": str(ckpt), "mean_action": a.mean, "learned_std": std.tolist(),
           **replay_training_env(env, sampled, a.steps)}
    print(format_train_replay(res))
    write_train_replay((a.out or run_dir) / "eval", res)
    return 0


def _envelopes(argv: list[str]) -> int:
    from dexplore.env.config import EnvConfig
    from dexplore.eval.envelopes import envelopes_by_phase, format_envelopes, write_envelopes
    from dexplore.eval.errors import EvalInputError

    from dexplore.learn.checkpoint import latest_checkpoint

    from .plot import _checkpoint_scopes, _read_scopes_file

    p = CliParser(prog="dexplore-eval envelopes", description=(
        "the RSE envelopes at the end of each run, by object group and reference phase"))
    p.add_argument("runs", nargs="+", type=Path, help="run folders (their newest checkpoint, or scopes.pt[.gz])")
    p.add_argument("--corpus", default=None, help="corpus folder of the runs (default: the bundled one)")
    a = p.parse_args(argv)
    phases = _corpus_phases(a.corpus)
    for run in a.runs:
        ckpt = latest_checkpoint(run / "checkpoints")
        scopes = (_checkpoint_scopes(ckpt) if ckpt is not None else None) or _read_scopes_file(run)
        if scopes is None:
            raise EvalInputError(f"{run}: no checkpoint holding a scope state and no scopes.pt")
        res = envelopes_by_phase(scopes, phases, fixed=EnvConfig().kappa_fixed, source=str(run))
        print(f"== {run.name}\n{format_envelopes(res)}", flush=True)
        write_envelopes(run / "eval", res)
    return 0


def main(argv: list[str]) -> int:
    """Run the subcommand ``argv[0]`` (one of :data:`SUBCOMMANDS`) with the rest of ``argv``."""
    return {"compare": _compare, "train-replay": _train_replay, "envelopes": _envelopes}[argv[0]](argv[1:])

