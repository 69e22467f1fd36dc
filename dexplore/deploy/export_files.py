"""The parts every export shares: the manifest, the model file (ONNX or TorchScript), the
format check and the folder written beside its place and renamed into it, so that it appears
whole or not at all. `export` (the state teacher) and `student_export` (the vision student) both
write through these."""

from __future__ import annotations

import shutil
import tempfile
import warnings
from pathlib import Path

import torch

from .errors import DeployError
from .graph import INPUTS, OUTPUTS
from .manifest import FORMAT_VERSION, MODEL_FILES, action_layout, observation_units

FORMATS = tuple(MODEL_FILES)
ONNX_OPSET = 17


def _goals(cfg) -> dict:
    """The references the export can track (the run's corpus), and those it trained on."""
    from dexplore.data.corpus import load_run_corpus

    corpus = load_run_corpus(cfg.corpus, cfg.references)
    trained = set(corpus.subset(cfg.split, cfg.max_sequences, cfg.sequences).names)
    seqs = [{"name": r.name, "object": r.object_id, "frames": int(r.num_frames), "fps": float(r.fps),
             "split": split, "trained_on": r.name in trained}
            for r, split in zip(corpus.references, corpus.splits)]
    return {"corpus": cfg.corpus, "references": list(cfg.references), "sequences": seqs}


def build_manifest(cfg, hand, layout, num_obs: int, fmt: str, source: dict) -> dict:
    """The manifest of a teacher export (see `docs/deploy.md`)."""
    from dexplore.env.hand_points import observation_layout, surface_points

    sim, env = cfg.sim, cfg.env
    blocks = [{"name": n, "start": s, "size": k, "units": observation_units(n)}
              for n, s, k in observation_layout(hand, env.horizons)]
    C, J = hand.num_actions, len(layout.finger_names)
    return {
        "format_version": FORMAT_VERSION, "kind": "teacher", "format": fmt, "model_file": MODEL_FILES[fmt],
        "source": source,
        "io": {"inputs": {"obs": [num_obs], "prev_applied": [C], "wrist_pose": [7]},
               "outputs": {"action": [C], "applied": [C], "wrist_target": [7], "finger_target": [J]},
               "batch_axis": 0, "dtype": "float32"},
        "hand": {"name": hand.name, "spec": str(env.hand), "finger_joints": list(layout.finger_names),
                 "finger_lower": [float(x) for x in layout.finger_lower],
                 "finger_upper": [float(x) for x in layout.finger_upper],
                 "actuated_joints": list(hand.actuated_joints),
                 "actuated_slots": [int(x) for x in layout.actuated_finger],
                 "mimic": [{"joint": m.joint, "driver": m.driver, "multiplier": float(m.multiplier),
                            "offset": float(m.offset)} for m in hand.mimic_joints],
                 "keypoints": list(layout.keypoint_names), "contact_bodies": list(layout.contact_body_names),
                 "surface_points": [{"name": p.name, "body": p.body, "offset": list(p.offset)}
                                    for p in surface_points(hand)],
                 "wrist_parent_frame": [float(x) for x in layout.wrist_X_p]},
        "control": {"rate_hz": 1.0 / sim.control_dt, "dt_s": sim.control_dt, "action_smoothing": env.action_smoothing,
                    "wrist_pos_scale_m": sim.wrist_pos_scale, "wrist_rot_scale_rad": sim.wrist_rot_scale,
                    "wrist_frame": sim.wrist_frame},
        "observation": {"size": num_obs, "horizons": list(env.horizons), "heading_only": env.heading_only,
                        "surface_max_dist_m": env.surface_max_dist, "ref_contact_dist_m": env.ref_contact_dist,
                        "blocks": blocks},
        "action": {"size": C, "blocks": action_layout(hand, sim.wrist_pos_scale, sim.wrist_rot_scale, sim.wrist_frame)},
        "goals": _goals(cfg),
    }


def write_model(graph: torch.nn.Module, fmt: str, path: Path, example: tuple, inputs=INPUTS, outputs=OUTPUTS) -> None:
    """Trace ``graph`` on ``example`` (batch-1 tensors, in ``inputs`` order) into ``path``: TorchScript, or ONNX
    with a dynamic batch axis."""
    with warnings.catch_warnings():  # torch marks both writers deprecated; both are what the runtimes read
        warnings.simplefilter("ignore", DeprecationWarning)
        # the shape checks inside the models are meant to be fixed at trace time (the batch stays dynamic)
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        if fmt == "torchscript":
            traced = torch.jit.trace(graph, example, check_trace=False)
            torch.jit.save(traced, str(path))
            return
        batch = {name: {0: "batch"} for name in tuple(inputs) + tuple(outputs)}
        torch.onnx.export(graph, example, str(path), input_names=list(inputs), output_names=list(outputs),
                          dynamic_axes=batch, opset_version=ONNX_OPSET, dynamo=False)


def check_format(fmt: str) -> None:
    """DeployError for an unknown format, or ONNX without the onnx package."""
    if fmt not in FORMATS:
        raise DeployError(f"--format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if fmt == "onnx":
        try:
            import onnx  # noqa: F401  (torch's ONNX writer needs it)
        except ImportError:
            raise DeployError("--format onnx needs the onnx package (pip install 'dexplore[deploy]')") from None


def check_out(out: Path) -> None:
    if out.exists() and not (out.is_dir() and not any(out.iterdir())):
        raise DeployError(f"{out}: already exists (remove it or pass another --out)")


def write_folder(out: Path, write) -> None:
    """Call ``write(tmp)`` on a fresh folder beside ``out``, then rename it to ``out`` (removed on failure)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        write(tmp)
        if out.exists():
            out.rmdir()
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
