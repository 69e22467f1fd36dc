"""Evaluate a trained policy on the splits of a corpus and write the run's report
(``RUN/eval/``): per-split tables, failure phases (and hand tracking), ``summary.json`` and
``table1.md``; or its evaluation with the training noise."""

from __future__ import annotations

import collections
import dataclasses
import json
from pathlib import Path

from dexplore.data.reference import ReferenceError

from .noisy import evaluate_noisy, format_noisy, write_noisy
from .phases import corpus_phases, format_failure_phases, write_failure_phases
from .rollout import evaluate, table1_markdown, table2_markdown, write_eval
from .tracking import hand_tracking, write_tracking

__all__ = ["evaluate_noisy_run", "evaluate_run", "split_summary_line"]


def trained_names(cfg, split: str) -> tuple[str, ...]:
    """The sequences of ``split`` a run's evaluation is restricted to: for a run trained on named
    sequences (`TrainConfig.sequences`), its training split is evaluated on those; every other
    split, and any split of a run trained on a whole split, whole (empty)."""
    names = tuple(getattr(cfg, "sequences", ()))
    return names if names and split == cfg.split else ()


def split_names(corpus, splits, names: tuple[str, ...]) -> dict[str, tuple[str, ...]]:
    """Split -> those of ``names`` its sequences hold (corpus order is kept by
    `Corpus.subset`). EvalInputError naming every name that none of ``splits`` holds."""
    from .errors import EvalInputError

    held = {s: set(corpus.split(s).names) for s in splits}
    missing = [n for n in names if not any(n in h for h in held.values())]
    if missing:
        raise EvalInputError(f"--sequences: {', '.join(map(repr, missing))} not in the evaluated split(s) "
                             f"{', '.join(splits)} of the corpus")
    return {s: tuple(n for n in names if n in held[s]) for s in splits}


def evaluate_run(run_dir: Path, policy, cfg, hand, corpus, device: str, splits=None, max_sequences=None,
                 repeats: int = 1, perturb: float = 0.0, sim_overrides: dict | None = None, seed: int = 0,
                 tracking: bool = False, export_references: Path | None = None, source: str = "",
                 method: str | None = None, latent_samples: bool = False, export_failed: bool = False,
                 names: tuple[str, ...] = ()) -> dict:
    """Evaluate ``policy`` on the splits of ``corpus``; writes RUN/eval/. Returns the summary.
    ``cfg``: the run's `TrainConfig` (its env, sim and evaluation settings). ``repeats`` /
    ``perturb`` / ``seed``: see `dexplore.eval.rollout.evaluate`. ``sim_overrides``: `SimConfig` fields
    that replace the run's (validated here), recorded in the summary. A split the corpus has
    no sequence of is skipped, saying so. Beside each split's tables, ``<split>_phases.json`` /
    ``.txt`` (`dexplore.eval.phases`), ``table2.md`` (the vision metrics) and, with ``tracking``,
    ``<split>_tracking.json`` / ``.txt`` (`dexplore.eval.tracking`). ``export_references``: a folder
    the successful rollouts are written to as robot references, the failed ones too with
    ``export_failed`` (`dexplore.eval.export_references`; ``source`` names the policy). ``method``: the tables' method name (default: from ``cfg.env.rse`` and
    ``cfg.env.task``). ``latent_samples``: the ``repeats`` are a student's prior samples of its
    latent (no palm offset), which the printed summary line says (:func:`split_summary_line`).
    ``names``: evaluate only the sequences of these names, in each split that holds some of them
    (a split holding none is skipped, saying so); EvalInputError before any rollout when a name
    is in none of ``splits``. Empty: :func:`trained_names`."""
    out = Path(run_dir) / "eval"
    splits = splits or cfg.eval_splits
    picked = split_names(corpus, splits, names)
    max_sequences = cfg.eval_max_sequences if max_sequences is None else max_sequences
    env_cfg = dataclasses.replace(cfg.env, device=device)
    sim_cfg = dataclasses.replace(cfg.sim, **(sim_overrides or {})).validate()
    summary = {"hand": hand.name, "rse": cfg.env.rse, "splits": {}}
    if sim_overrides:
        summary["sim_overrides"] = dict(sim_overrides)
        print("dexplore-eval: physics changed from the run's: "
              + ", ".join(f"{k} {getattr(cfg.sim, k)} -> {v}" for k, v in sim_overrides.items()), flush=True)
    for split in splits:
        if names and not picked[split]:
            print(f"dexplore-eval: skipped {split}: none of --sequences {', '.join(names)} is in it")
            continue
        try:
            sub = corpus.subset(split, max_sequences, picked[split] if names else trained_names(cfg, split))
        except ReferenceError as e:
            print(f"dexplore-eval: skipped {split}: {e}")
            continue
        what = "prior samples" if latent_samples else "rollouts"
        print(f"dexplore-eval: {split}: {len(sub)} sequences x {repeats} {what} each, {len(sub) * repeats} worlds",
              flush=True)  # before the build's progress lines, which a dexplore-train run prefixes with its own name
        result = evaluate(policy, hand, sub, env_cfg, sim_cfg, repeats=repeats, perturb=perturb, seed=seed,
                          record=tracking or export_references is not None)
        write_eval(out, split, result)
        if export_references is not None:
            from dexplore.data.robot_reference import save_robot_reference

            from .export_references import rollouts_as_robot_references

            robots = rollouts_as_robot_references(result, hand, str(cfg.env.hand), sub, source, failed=export_failed)
            for robot in robots:
                save_robot_reference(robot, Path(export_references) / f"{robot.name}.npz")
            which = "rollouts" if export_failed else "successful rollouts (--export-failed adds the failed ones)"
            print(f"dexplore-eval: {split}: {len(robots)} of {len(result['rollouts'])} {which} exported as robot "
                  f"references to {export_references}", flush=True)
        phases = corpus_phases(sub)
        stops = write_failure_phases(out, split, result["sequences"], phases)
        if tracking:
            write_tracking(out, split, hand_tracking(result, phases))
        summary["splits"][split] = result["overall"]
        print(split_summary_line(split, result["overall"], latent_samples), flush=True)
        ended = collections.Counter(r["ended_by"] for r in result["sequences"] if not r["success"])
        if ended:
            print(f"dexplore-eval: {split}: failed rollouts ended by "
                  + ", ".join(f"{k} {v}" for k, v in ended.most_common()), flush=True)
        print(format_failure_phases(f"dexplore-eval: {split}", stops).splitlines()[0], flush=True)
        if result["overall"]["overflowed_rollouts"]:
            print(f"dexplore-eval: {split}: {result['overall']['overflowed_rollouts']} rollouts lost contacts or "
                  f"constraint rows to full MuJoCo Warp buffers (raise --sim nconmax=... / njmax=...)", flush=True)
    if not summary["splits"]:  # else the empty tables below would replace the run's earlier ones
        from .errors import EvalInputError

        raise EvalInputError(f"{cfg.corpus or 'the bundled corpus'}: no sequences in split(s) {', '.join(splits)}; "
                             f"nothing evaluated, {out} left as it was")
    if method is None:
        method = "Dexplore" if cfg.env.rse else "Dexplore (w/o RSE)"
        if cfg.env.task == "strict":
            method = "DexTrack-style strict tracker"
    if sim_overrides:
        method += " [sim " + ", ".join(f"{k}={v}" for k, v in sim_overrides.items()) + "]"
    (out / "table1.md").write_text(table1_markdown(summary["splits"], hand.name, method) + "\n")
    (out / "table2.md").write_text(table2_markdown(summary["splits"], hand.name, method) + "\n")
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def split_summary_line(split: str, o: dict, latent_samples: bool = False) -> str:
    """The one line dexplore-eval prints per split from its overall results ``o`` (the rollout
    summary of `dexplore.eval.rollout.evaluate`). With several rollouts per sequence
    (``o["repeats"]`` > 1; absent: 1) it gives the success rate's standard error and how the rollouts differ: palm offsets up to
    ``o["perturb_m"]`` (--repeats), or ``latent_samples``: prior samples of a student's latent."""
    k, spread = o.get("repeats", 1), ""
    if k > 1:
        how = (f"{k} prior samples per sequence" if latent_samples
               else f"{k} rollouts each, palm moved up to {1000 * o['perturb_m']:.0f} mm")
        spread = f" (+- {o['success_rate_sem']:.1f} standard error over {how})"
    line = (f"dexplore-eval: {split}: success {o['success_rate']:.1f}%{spread} over {o['sequences']} sequences, "
            f"T_err {o['T_err_all']:.2f} cm, R_err {o['R_err_all']:.3f} rad, E_finger {o['E_finger_all']:.2f} cm; "
            f"vision success {o['vision_success_rate']:.1f}%, contact ratio {o['contact_ratio']:.1f}%")
    if "fingertip_spread_cm" in o:
        line += (f"; fingertip spread over {'prior samples' if latent_samples else 'repeats'} "
                 f"{o['fingertip_spread_cm']:.2f} cm")
    return line


def evaluate_noisy_run(run_dir: Path, inference, learned_std, cfg, hand, corpus, device: str, scales, *,
                       learned: bool = False, channels: str = "all", splits=None, max_sequences: int = 0,
                       repeats: int = 1, perturb: float = 0.0, seed: int = 0) -> dict:
    """Per split, :func:`dexplore.eval.noisy.evaluate_noisy` of the policy ``inference`` (its
    `InferencePolicy` module; ``learned_std`` (A,) its action std, which the std ``scales`` multiply
    when ``learned``); writes ``RUN/eval/<split>_noisy.json`` / ``.txt`` only, leaving the
    deterministic evaluation's files alone. ``cfg``: the run's `TrainConfig`. Returns split -> result."""
    out = Path(run_dir) / "eval"
    env_cfg = dataclasses.replace(cfg.env, device=device)
    results = {}
    for split in splits or cfg.eval_splits:
        try:
            sub = corpus.subset(split, max_sequences, trained_names(cfg, split))
        except ReferenceError as e:
            print(f"dexplore-eval: skipped {split}: {e}")
            continue
        res = evaluate_noisy(inference, scales, hand, sub, env_cfg, cfg.sim, learned_std=learned_std if learned else None,
                             channels=channels, repeats=repeats, perturb=perturb, seed=seed)
        write_noisy(out, split, res)
        print(f"dexplore-eval: {split}:\n{format_noisy(res)}", flush=True)
        results[split] = res
    return results
