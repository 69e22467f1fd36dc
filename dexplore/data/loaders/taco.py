"""TACO sequences -> :class:`Reference` (FACTS.md 5.2).

Layout under the TACO root::

    Hand_Poses/<triplet>/<seq>/right_hand.pkl        per frame: hand_pose (48,) axis-angle, hand_trans (3,)
    Hand_Poses/<triplet>/<seq>/right_hand_shape.pkl  hand_shape (10,) betas
    Object_Poses/<triplet>/<seq>/tool_<id>.npy       (T, 4, 4) object-to-world transforms
    Object_Models/<id>_cm.obj                        object mesh in centimetres

The hand pickles are Python pickles (TACO's format): load only trusted files. MANO is run
wrist-centred and then moved to ``hand_trans``, as TACO's own loader does. We assume the
object poses map the mesh scaled to metres into TACO's world in metres; the mesh is written
once, in metres, to ``mesh_dir`` and referenced by path.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np

from dexplore.data.loaders.mano import mano_forward, mano_model_file
from dexplore.data.processing import CONTROL_FPS, resample
from dexplore.data.reference import Reference, ReferenceError
from dexplore.data.rotations import matrix_to_quat

__all__ = ["TACO_FPS", "read_taco_object", "read_taco_hand", "load_taco"]

TACO_FPS = 30.0
"""Frame rate of TACO's pose annotations [Hz] (assumed; override with ``source_fps``)."""


def _default_mesh_dir() -> Path:
    return Path.home() / ".cache" / "dexplore" / "taco_meshes"


def read_taco_object(root: str | Path, triplet: str, seq: str, *, role: str = "tool", mesh_dir: str | Path | None = None):
    """Object poses and metre-scaled mesh of one TACO sequence.

    Returns:
        (pos (T, 3) [m], quat (T, 4) xyzw, mesh path (metres, written to ``mesh_dir``),
        object model id).
    """
    root = Path(root)
    folder = root / "Object_Poses" / triplet / seq
    files = sorted(folder.glob(f"{role}_*.npy"))
    if not files:
        raise ReferenceError(f"{folder}: no {role}_<id>.npy object pose file")
    pose_file = files[0]
    model_id = pose_file.stem[len(role) + 1 :]
    try:
        poses = np.load(pose_file, allow_pickle=False).astype(np.float64)
    except Exception as exc:
        raise ReferenceError(f"{pose_file}: cannot read object poses ({exc})") from None
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or poses.shape[0] == 0:
        raise ReferenceError(f"{pose_file}: object poses must have shape (T, 4, 4), got {poses.shape}")
    if not np.all(np.isfinite(poses)):
        raise ReferenceError(f"{pose_file}: object poses hold NaN/Inf")
    rot = poses[:, :3, :3]
    if np.abs(np.linalg.det(rot) - 1.0).max() > 1e-3:
        raise ReferenceError(f"{pose_file}: object pose rotations are not rotations (det != 1)")
    mesh_cm = root / "Object_Models" / f"{model_id}_cm.obj"
    if not mesh_cm.is_file():
        raise ReferenceError(f"{pose_file}: object model {mesh_cm} not found")
    out_dir = Path(mesh_dir) if mesh_dir is not None else _default_mesh_dir()
    mesh_m = out_dir / f"taco_{model_id}_m.obj"
    if not mesh_m.is_file() or mesh_m.stat().st_mtime < mesh_cm.stat().st_mtime:
        import trimesh

        mesh = trimesh.load(mesh_cm, force="mesh")
        mesh.apply_scale(0.01)
        out_dir.mkdir(parents=True, exist_ok=True)
        mesh.export(mesh_m)
    return poses[:, :3, 3], matrix_to_quat(rot), mesh_m, model_id


def _load_pickle(path: Path):
    if not path.is_file():
        raise ReferenceError(f"{path}: no such file")
    try:
        with open(path, "rb") as f:
            return pickle.load(f)  # TACO's format; trusted dataset files only
    except Exception as exc:
        raise ReferenceError(f"{path}: cannot read pickle ({exc})") from None


def read_taco_hand(root: str | Path, triplet: str, seq: str, side: str = "right"):
    """MANO parameters of one TACO hand: (hand_pose (T, 48), hand_trans (T, 3), betas (10,))."""
    folder = Path(root) / "Hand_Poses" / triplet / seq
    frames = _load_pickle(folder / f"{side}_hand.pkl")
    shape = _load_pickle(folder / f"{side}_hand_shape.pkl")
    items = [frames[k] for k in sorted(frames)] if isinstance(frames, dict) else list(frames)
    try:
        pose = np.stack([np.asarray(f["hand_pose"], np.float64).reshape(48) for f in items])
        trans = np.stack([np.asarray(f["hand_trans"], np.float64).reshape(3) for f in items])
        betas = np.asarray(shape["hand_shape"] if isinstance(shape, dict) else shape, np.float64).reshape(-1)
    except (KeyError, TypeError, ValueError) as exc:
        raise ReferenceError(f"{folder}: bad TACO hand pose data ({exc!r})") from None
    return pose, trans, betas


def load_taco(
    root: str | Path,
    triplet: str,
    seq: str,
    *,
    mano_model_dir: str | Path | None = None,
    side: str = "right",
    source_fps: float = TACO_FPS,
    fps: float = CONTROL_FPS,
    mesh_dir: str | Path | None = None,
    table_height: float = 0.0,
) -> Reference:
    """One TACO sequence (tool object + one hand) as a reference at ``fps``.

    ``table_height`` [m] is subtracted from every z so the table top is z = 0."""
    where = f"{Path(root) / 'Hand_Poses' / triplet / seq}"
    model_file = mano_model_file(mano_model_dir, side, where)
    obj_pos, obj_quat, mesh_path, model_id = read_taco_object(root, triplet, seq, mesh_dir=mesh_dir)
    pose, trans, betas = read_taco_hand(root, triplet, seq, side)
    if len(pose) != len(obj_pos):
        raise ReferenceError(f"{where}: {len(pose)} hand frames but {len(obj_pos)} object frames")
    keypoints, rotations = mano_forward(model_file, side, pose[:, :3], pose[:, 3:], None, betas=betas[:10])
    keypoints = keypoints - keypoints[:, :1] + trans[:, None]
    shift = np.array([0.0, 0.0, table_height])
    ref = Reference(
        name=f"{triplet}_{seq}",
        keypoints=keypoints - shift,
        joint_rotations=rotations,
        object_pos=obj_pos - shift,
        object_quat=obj_quat,
        object_id=str(mesh_path),
        fps=source_fps,
        side=side,
        meta={"source": "TACO", "triplet": triplet, "sequence": seq, "object_model": model_id},
    )
    return resample(ref, fps)
