"""Export a run's policy: one model file (ONNX or TorchScript) and the manifest (`manifest`).
A state teacher's file holds the observation normalizer, the actor and the action
post-processing (`graph.TeacherGraph`); a vision student's (a dexplore-distill run) is
`student_export`'s. The folder appears whole or not at all: it is written beside ``out`` and
renamed."""

from __future__ import annotations

import json
from pathlib import Path

import torch

from .errors import DeployError
from .export_files import FORMATS, build_manifest, check_format, check_out, write_folder, write_model
from .graph import TeacherGraph
from .manifest import MANIFEST, MODEL_FILES

__all__ = ["export_run", "FORMATS"]


def export_run(run: Path, fmt: str, out: Path | None = None, config: Path | None = None) -> Path:
    """Export the policy of ``run`` (a run folder, its latest checkpoint, or a checkpoint file;
    ``config``: the train_config.json of a checkpoint kept outside its run) as ``fmt`` ("onnx" or
    "torchscript") into ``out`` (default RUN/export-FMT): the teacher of a dexplore-train run, the
    student of a dexplore-distill run. Returns the folder. A bad run, checkpoint or folder fails
    before anything is written (DeployError, CheckpointError, RunFolderError, PresetError from
    `resolve_run`, each one line)."""
    from dexplore.assets import load_hand
    from dexplore.env.hand_points import check_policy_inputs
    from dexplore.learn.policy_file import load_policy
    from dexplore.learn.run_folder import resolve_run
    from dexplore.sim.builder import hand_only_layout

    from dexplore.learn.student_actor import student_run

    check_format(fmt)
    if student_run(Path(run)) is not None:
        from .student_export import export_student

        return export_student(Path(run), fmt, out)
    run_dir, ckpt, cfg = resolve_run(Path(run), config)
    out = Path(out) if out is not None else run_dir / f"export-{fmt}"
    check_out(out)
    policy, ck = load_policy(ckpt, "cpu")
    policy = getattr(policy, "__wrapped__", policy)
    hand = load_hand(cfg.env.hand)
    if cfg.env.task == "strict":  # the deployed observer builds the main task's row only
        raise DeployError(f"{ckpt}: a strict-tracker policy (--task strict) observes robot-reference joint targets "
                          f"that the exported observer does not build; export a Dexplore policy")
    num_obs = int(ck["model"]["actor.0.weight"].shape[1])
    check_policy_inputs(ckpt, num_obs, hand, cfg.env.horizons)
    if ck["model"]["log_std"].shape[0] != hand.num_actions:
        raise DeployError(f"{ckpt}: the policy has {ck['model']['log_std'].shape[0]} actions, the {hand.name} hand "
                          f"takes {hand.num_actions}")
    layout = hand_only_layout(hand, cfg.sim)
    graph = TeacherGraph(policy, layout, cfg.env.action_smoothing, cfg.sim.wrist_pos_scale, cfg.sim.wrist_rot_scale,
                         cfg.sim.wrist_frame).eval()
    source = {"run": str(run_dir.resolve()), "checkpoint": str(Path(ckpt).resolve()),
              "iteration": ck.get("iteration"), "policy_only": bool(ck.get("policy_only", False))}
    manifest = build_manifest(cfg, hand, layout, num_obs, fmt, source)
    example = (torch.zeros(1, num_obs), torch.zeros(1, hand.num_actions), torch.tensor([[0.0, 0.0, 0.3, 0, 0, 0, 1.0]]))

    def write(tmp: Path) -> None:
        write_model(graph, fmt, tmp / MODEL_FILES[fmt], example)
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=2))

    write_folder(out, write)
    return out
