"""TACO sequences -> :class:`Reference` (FACTS.md 5.2).

Layout under the TACO root::

    Hand_Poses/<triplet>/<seq>/right_hand.pkl        per frame: hand_pose (48,) axis-angle, hand_trans (3,)
    Hand_Poses/<triplet>/<seq>/right_hand_shape.pkl  hand_shape (10,) betas
    Object_Poses/<triplet>/<seq>/tool_<id>.npy       (T, 4, 4) object-to-world transforms
    Object_Models/<id>_cm.obj                        object mesh in centimetres (or <id>.obj)

Hand pickles may hold a dict of frames (frame id -> {hand_pose, hand_trans}; ids sorted
numerically), a list of such frames, or one dict of (T, 48) / (T, 3) arrays. Object poses may be
(T, 4, 4), (T, 3, 4) or flattened (T, 16). The mesh unit is checked, not assumed: centimetres when
that gives a hand-held size (5 mm to 2 m), else metres or millimetres (:func:`mesh_unit_scale`);
the metre mesh's file name carries the factor (``taco_<id>_x<scale>_m.obj``).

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

__all__ = ["TACO_FPS", "read_taco_object", "read_taco_hand", "load_taco", "mesh_unit_scale"]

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
    if poses.ndim == 2 and poses.shape[1] in (12, 16):  # row-major flattened 3x4 / 4x4 transforms
        poses = poses.reshape(len(poses), -1, 4)
    if poses.ndim != 3 or poses.shape[1:] not in ((4, 4), (3, 4)) or poses.shape[0] == 0:
        raise ReferenceError(f"{pose_file}: object poses must have shape (T, 4, 4) (or (T, 3, 4), (T, 16)), got {poses.shape}")
    if not np.all(np.isfinite(poses)):
        raise ReferenceError(f"{pose_file}: object poses hold NaN/Inf")
    rot = poses[:, :3, :3]
    if np.abs(np.linalg.det(rot) - 1.0).max() > 1e-3:
        raise ReferenceError(f"{pose_file}: object pose rotations are not rotations (det != 1)")
    candidates = [root / "Object_Models" / f"{model_id}{tail}" for tail in ("_cm.obj", ".obj")]
    mesh_src = next((c for c in candidates if c.is_file()), None)
    if mesh_src is None:
        raise ReferenceError(f"{pose_file}: object model {candidates[0]} not found")
    import trimesh

    try:
        mesh = trimesh.load(mesh_src, force="mesh")
        extent = float(np.max(mesh.extents))
    except Exception as exc:
        raise ReferenceError(f"{mesh_src}: cannot read the object mesh ({exc})") from None
    scale = mesh_unit_scale(extent, mesh_src, cm_named=mesh_src.name.endswith("_cm.obj"))
    out_dir = Path(mesh_dir) if mesh_dir is not None else _default_mesh_dir()
    mesh_m = out_dir / f"taco_{model_id}_x{scale:g}_m.obj"
    if not mesh_m.is_file() or mesh_m.stat().st_mtime < mesh_src.stat().st_mtime:
        mesh.apply_scale(scale)
        out_dir.mkdir(parents=True, exist_ok=True)
        mesh.export(mesh_m)
    return poses[:, :3, 3], matrix_to_quat(rot), mesh_m, model_id


HAND_HELD_EXTENT = (0.005, 2.0)
"""Largest bounding-box side [m] a hand-held object mesh can have (as ``dexplore.assets.meshes``)."""


def mesh_unit_scale(extent: float, where: Path, *, cm_named: bool = True) -> float:
    """Factor from a TACO mesh's file units to metres, from its largest side ``extent`` (file
    units): centimetres (0.01) when that makes a hand-held size, as TACO's ``<id>_cm.obj``
    names say, else metres (1) or millimetres (0.001), tried in the order the name suggests;
    a :class:`ReferenceError` naming the file when no unit fits."""
    lo, hi = HAND_HELD_EXTENT
    order = (0.01, 1.0, 0.001) if cm_named else (1.0, 0.01, 0.001)
    for scale in order:
        if lo <= extent * scale <= hi:
            return scale
    raise ReferenceError(f"{where}: largest side {extent:.4g} (file units) is no hand-held object in cm, m or mm "
                         f"([{lo}, {hi}] m)")


def _load_pickle(path: Path):
    if not path.is_file():
        raise ReferenceError(f"{path}: no such file")
    try:
        with open(path, "rb") as f:
            return pickle.load(f)  # TACO's format; trusted dataset files only
    except Exception as exc:
        raise ReferenceError(f"{path}: cannot read pickle ({exc})") from None


def _frame_order(keys) -> list:
    """Frame keys in time order: numerically when they are integers or digit strings ("2" before "10")."""
    keys = list(keys)
    if all(isinstance(k, (int, np.integer)) or (isinstance(k, str) and k.strip().isdigit()) for k in keys):
        return sorted(keys, key=lambda k: int(k))
    return sorted(keys, key=str)


def _as_array(v, n: int, what: str, where: Path) -> np.ndarray:
    """``v`` (array, list or tensor) as float64 (T, n); one frame's (n,) / (1, n) counts as T = 1."""
    try:
        a = np.asarray(v.detach().cpu().numpy() if hasattr(v, "detach") else v, np.float64)
    except (TypeError, ValueError) as exc:
        raise ReferenceError(f"{where}: {what} is not numeric ({type(v).__name__}: {exc})") from None
    if a.size % n or a.size == 0:
        raise ReferenceError(f"{where}: {what} has shape {a.shape}, expected {n} values per frame")
    return a.reshape(-1, n)


def _hand_arrays(frames, where: Path) -> tuple[np.ndarray, np.ndarray]:
    """(hand_pose (T, 48), hand_trans (T, 3)) from the layouts TACO's pickles come in: a dict of
    frames (frame id -> {"hand_pose", "hand_trans"}), a list of such frames, or one dict of
    per-sequence arrays {"hand_pose": (T, 48), "hand_trans": (T, 3)}."""
    if isinstance(frames, dict) and {"hand_pose", "hand_trans"} <= set(frames):
        pose, trans = (_as_array(frames[k], n, k, where) for k, n in (("hand_pose", 48), ("hand_trans", 3)))
    else:
        if isinstance(frames, dict):
            items = [(k, frames[k]) for k in _frame_order(frames)]
        elif isinstance(frames, (list, tuple)):
            items = list(enumerate(frames))
        else:
            raise ReferenceError(f"{where}: expected a dict or list of frames, got {type(frames).__name__}")
        if not items:
            raise ReferenceError(f"{where}: no frames")
        rows = {"hand_pose": [], "hand_trans": []}
        for k, f in items:
            if not isinstance(f, dict) or not {"hand_pose", "hand_trans"} <= set(f):
                got = sorted(map(str, f))[:6] if isinstance(f, dict) else type(f).__name__
                raise ReferenceError(f"{where}: frame {k!r} must be a dict with 'hand_pose' (48) and 'hand_trans' (3), "
                                     f"got {got}")
            for key, n in (("hand_pose", 48), ("hand_trans", 3)):
                a = _as_array(f[key], n, f"frame {k!r} {key}", where)
                if len(a) != 1:
                    raise ReferenceError(f"{where}: frame {k!r} {key} holds {len(a)} frames, expected one")
                rows[key].append(a[0])
        pose, trans = np.stack(rows["hand_pose"]), np.stack(rows["hand_trans"])
    if len(pose) != len(trans):
        raise ReferenceError(f"{where}: {len(pose)} hand_pose frames but {len(trans)} hand_trans frames")
    if not (np.isfinite(pose).all() and np.isfinite(trans).all()):
        raise ReferenceError(f"{where}: hand poses hold NaN/Inf")
    return pose, trans


def read_taco_hand(root: str | Path, triplet: str, seq: str, side: str = "right"):
    """MANO parameters of one TACO hand: (hand_pose (T, 48), hand_trans (T, 3), betas (10,)).
    Every layout problem is a :class:`ReferenceError` naming the file (:func:`_hand_arrays`)."""
    folder = Path(root) / "Hand_Poses" / triplet / seq
    pose_file, shape_file = folder / f"{side}_hand.pkl", folder / f"{side}_hand_shape.pkl"
    pose, trans = _hand_arrays(_load_pickle(pose_file), pose_file)
    shape = _load_pickle(shape_file)
    betas = shape["hand_shape"] if isinstance(shape, dict) and "hand_shape" in shape else shape
    if isinstance(shape, dict) and "hand_shape" not in shape:
        raise ReferenceError(f"{shape_file}: expected a dict with 'hand_shape' (10 betas), got keys {sorted(map(str, shape))[:6]}")
    betas = _as_array(betas, 1, "hand_shape", shape_file).reshape(-1)
    if len(betas) < 10:
        raise ReferenceError(f"{shape_file}: hand_shape has {len(betas)} values, expected 10 betas")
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
