"""The JSON manifest beside an exported policy (``manifest.json``): what the model file takes
and returns, the hand it drives, the observation and action layouts with units, the control
rate and the goals it can track. `docs/deploy.md` describes every field."""

from __future__ import annotations

import json
from pathlib import Path

from .errors import DeployError

__all__ = ["MANIFEST", "FORMAT_VERSION", "observation_units", "action_layout", "read_manifest"]

MANIFEST = "manifest.json"
FORMAT_VERSION = 1
MODEL_FILES = {"onnx": "policy.onnx", "torchscript": "policy.pt"}

_STATE_UNITS = {
    "joint_pos": "rad (finger joints, model order)", "joint_vel": "rad/s", "prev_action": "[-1, 1] applied action",
    "keypoint_pos": "m, root frame, relative to the root", "root_height": "m, world z", "gravity": "unit vector, root frame",
    "root_lin_vel": "m/s, root frame", "root_ang_vel": "rad/s, root frame", "obj_pos": "m, root frame, relative to the root",
    "obj_rot": "6D rotation (two matrix columns), root frame", "obj_lin_vel": "m/s, root frame",
    "obj_ang_vel": "rad/s, root frame", "surf_vec": "m, root frame (point -> nearest object surface)",
    "contact": "0/1 per contact body"}
_GOAL_UNITS = {
    "kp_delta": "m, root frame (reference - robot, mapped keypoints)", "wrist_rot_delta": "6D rotation, root frame",
    "obj_pos_delta": "m, root frame", "obj_rot_delta": "6D rotation, root frame",
    "surf_delta": "m, root frame (reference D - robot D, mapped keypoints)", "contact_delta": "-1/0/1 per contact pair",
    "ref_keypoints": "m, root frame, relative to the root (21 MANO keypoints)", "ref_wrist_rot": "6D rotation, root frame",
    "ref_obj_pos": "m, root frame, relative to the root", "ref_obj_rot": "6D rotation, root frame",
    "ref_manip": "0/1 (the reference manipulates the object)"}


def observation_units(name: str) -> str:
    """The units of an observation block (``goal{j}/`` prefixes stripped)."""
    base = name.split("/", 1)[-1]
    return _STATE_UNITS.get(base) or _GOAL_UNITS[base]


def action_layout(hand, pos_scale: float, rot_scale: float, wrist_frame: str) -> list[dict]:
    """The action row's blocks: wrist residuals, then one channel per actuated finger joint."""
    frame = "the palm's own frame" if wrist_frame == "root" else "the world frame"
    return [{"name": "wrist_pos", "start": 0, "size": 3,
             "units": f"[-1, 1] x {pos_scale} m, residual in {frame}"},
            {"name": "wrist_rot", "start": 3, "size": 3,
             "units": f"[-1, 1] x {rot_scale} rad, axis-angle residual in {frame}"},
            {"name": "fingers", "start": 6, "size": hand.num_actuated,
             "units": "[-1, 1]: -1 the joint's lower limit, +1 its upper", "joints": list(hand.actuated_joints)}]


def read_manifest(export_dir: Path) -> dict:
    """The manifest of an export folder, checked: DeployError naming the file otherwise."""
    path = Path(export_dir) / MANIFEST
    if not path.is_file():
        raise DeployError(f"{path}: no manifest (not a dexplore-export folder)")
    try:
        m = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DeployError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(m, dict) or m.get("format_version") != FORMAT_VERSION:
        raise DeployError(f"{path}: not a version-{FORMAT_VERSION} dexplore export manifest")
    missing = [k for k in ("kind", "format", "model_file", "hand", "observation", "action", "control", "io", "goals")
               if k not in m]
    if missing:
        raise DeployError(f"{path}: missing {', '.join(missing)}")
    if m["format"] not in MODEL_FILES or not (Path(export_dir) / m["model_file"]).is_file():
        raise DeployError(f"{path}: model file {m.get('model_file')!r} ({m.get('format')}) not found beside it")
    return m
