"""GRAB sequences (``grab/sN/<object>_<intent>_<n>.npz``) -> :class:`Reference`.

Fields used (FACTS.md 5.1; the file layouts accepted and the pickle rule:
:mod:`dexplore.data.loaders.grab_layout`): ``framerate`` (120; or ``fps``, ``frame_rate``,
``mocap_framerate``), ``n_frames`` (optional, checked), ``n_comps`` (hand PCA count, optional),
``obj_name``, ``rhand`` / ``lhand`` (``params``: ``global_orient`` (T, 3), ``hand_pose`` (T,
n_comps) PCA or (T, 45) axis-angle, or ``fullpose`` (T, 45); ``transl`` (T, 3); ``vtemp``:
subject hand template mesh path), ``object`` (``params``: ``global_orient`` (T, 3) axis-angle,
``transl`` (T, 3); ``object_mesh``: mesh path), ``table`` (``params`` as object;
``table_mesh``). Other groups (``body``, ``contact``, ...) are ignored. Paths are relative to
the GRAB root. Translations in millimetres are detected and converted (``unit=``); the
subject hand template and the object mesh must be in metres (checked by size).

GRAB's floor is z = 0; the reference is shifted down so the table top is z = 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from dexplore.data.loaders.grab_layout import (
    FRAMERATE_KEYS, TRANSL_KEYS, param_array, group_params, read_grab_file, translation_unit_scale,
)
from dexplore.data.loaders.mano import mano_forward, mano_model_file
from dexplore.data.processing import CONTROL_FPS, resample
from dexplore.data.reference import Reference, ReferenceError
from dexplore.data.rotations import axis_angle_to_quat, quat_rotate

__all__ = ["GrabSequence", "read_grab", "load_grab"]


@dataclass(frozen=True, eq=False)
class GrabSequence:
    """The parts of a GRAB file the loader uses (m, rad, Hz)."""

    path: Path
    obj_name: str
    framerate: float
    n_frames: int
    n_comps: int
    object_orient: np.ndarray
    """(T, 3) axis-angle."""
    object_transl: np.ndarray
    """(T, 3) [m]."""
    object_mesh: str
    """Mesh path as stored (relative to the GRAB root)."""
    table_orient: np.ndarray | None
    table_transl: np.ndarray | None
    table_mesh: str | None
    hands: dict[str, dict[str, Any]]
    """"right"/"left" -> {"global_orient" (T, 3), "hand_pose" (T, k), "num_pca_comps": k, or None
    when hand_pose is (T, 45) axis-angle, "transl" (T, 3) [m], "vtemp": str | None}."""
    unit_scale: float = 1.0
    """Factor the file's translations were multiplied by to give metres (0.001: millimetres)."""


def _hand(params: Mapping[str, Any], key: str, n_comps: int | None, t: int, where: str) -> dict[str, Any]:
    """One hand's (global_orient, hand_pose, transl) and how to read hand_pose.

    ``hand_pose`` (T, k) is k PCA coefficients (k = ``n_comps`` when the file gives it) or,
    with k = 45, axis-angle; without a usable ``hand_pose`` the 45 axis-angle values of
    ``fullpose`` (T, 45), or (T, 48) with the global orientation first, are used."""
    out: dict[str, Any] = {}
    full = param_array(params, key, ("fullpose",), t, (45, 48), where) if "fullpose" in params else None
    if full is not None and full.shape[1] == 48 and "global_orient" not in params:
        out["global_orient"] = full[:, :3]
    else:
        out["global_orient"] = param_array(params, key, ("global_orient",), t, (3,), where)
    out["transl"] = param_array(params, key, TRANSL_KEYS, t, (3,), where)
    pose = param_array(params, key, ("hand_pose",), t, tuple(range(1, 46)), where) if "hand_pose" in params else None
    if pose is not None and pose.shape[1] == 45:
        out["hand_pose"], out["num_pca_comps"] = pose, None
    elif pose is not None and n_comps in (None, pose.shape[1]):
        out["hand_pose"], out["num_pca_comps"] = pose, pose.shape[1]
    elif full is not None:
        out["hand_pose"], out["num_pca_comps"] = full[:, -45:], None
    elif pose is not None:
        raise ReferenceError(f"{where}: {key}.params.hand_pose holds {pose.shape[1]} PCA values per frame but n_comps is "
                             f"{n_comps}, and there is no fullpose")
    else:
        raise ReferenceError(f"{where}: {key}.params has neither 'hand_pose' nor 'fullpose'")
    return out


def _scalar(data: Mapping[str, Any], key: str, where: str) -> float:
    try:
        v = float(np.asarray(data[key]).reshape(()))
    except (TypeError, ValueError):
        raise ReferenceError(f"{where}: {key} must be one number, got {data[key]!r:.60}") from None
    if not np.isfinite(v):
        raise ReferenceError(f"{where}: {key} must be finite, got {v}")
    return v


def read_grab(path: str | Path, *, unit: str = "auto", source_fps: float | None = None) -> GrabSequence:
    """Parse a GRAB sequence file in any layout :mod:`~dexplore.data.loaders.grab_layout` accepts
    (no MANO needed). Translations are returned in metres: ``unit`` "auto" (metres or
    millimetres from their size), "m" or "mm". ``source_fps`` [Hz] replaces the file's frame rate
    (needed when it has none). Raises :class:`ReferenceError` naming the file and field."""
    path = Path(path)
    where = str(path)
    raw = read_grab_file(path)
    if source_fps is not None:
        fps = float(source_fps)
    else:
        key = next((k for k in FRAMERATE_KEYS if k in raw), None)
        if key is None:
            raise ReferenceError(f"{where}: GRAB file has no frame rate ({', '.join(FRAMERATE_KEYS)}); pass source_fps=")
        fps = _scalar(raw, key, where)
    if not fps > 0:
        raise ReferenceError(f"{where}: framerate must be > 0, got {fps!r}")
    obj = group_params(raw, "object", where)
    if obj is None:
        raise ReferenceError(f"{where}: GRAB file lacks key 'object' (the object's params)")
    t_file = int(_scalar(raw, "n_frames", where)) if "n_frames" in raw else None
    if t_file is not None and t_file <= 0:
        raise ReferenceError(f"{where}: n_frames must be > 0, got {t_file}")
    obj_transl = param_array(obj, "object", TRANSL_KEYS, t_file, (3,), where)
    t = len(obj_transl)
    obj_orient = param_array(obj, "object", ("global_orient",), t, (3,), where)
    n_comps = int(_scalar(raw, "n_comps", where)) if "n_comps" in raw else None
    tp = group_params(raw, "table", where)
    table_orient = table_transl = None
    if tp is not None:
        table_transl = param_array(tp, "table", TRANSL_KEYS, t, (3,), where)
        table_orient = param_array(tp, "table", ("global_orient",), t, (3,), where)
    hands = {}
    for side, key in (("right", "rhand"), ("left", "lhand")):
        hp = group_params(raw, key, where)
        if hp is not None:
            hands[side] = _hand(hp, key, n_comps, t, where)
            hands[side]["vtemp"] = raw[key].get("vtemp")
    scale = translation_unit_scale([obj_transl] + [h["transl"] for h in hands.values()]
                                   + ([table_transl] if table_transl is not None else []), unit, where)
    for h in hands.values():
        h["transl"] = h["transl"] * scale
    mesh = raw["object"].get("object_mesh") or ""
    table_mesh = raw["table"].get("table_mesh") if tp is not None else None
    name = raw.get("obj_name") or (Path(str(mesh)).stem if mesh else path.stem.split("_")[0])
    first_pca = next((h["num_pca_comps"] for h in hands.values() if h["num_pca_comps"]), None)
    return GrabSequence(
        path=path,
        obj_name=str(name.decode() if isinstance(name, bytes) else name),
        framerate=fps,
        n_frames=t,
        n_comps=n_comps if n_comps is not None else (first_pca or 45),
        object_orient=obj_orient,
        object_transl=obj_transl * scale,
        object_mesh=str(mesh),
        table_orient=table_orient,
        table_transl=None if table_transl is None else table_transl * scale,
        table_mesh=str(table_mesh) if table_mesh else None,
        hands=hands,
        unit_scale=scale,
    )


MESH_SIZES_M = {"subject hand template": (0.05, 0.5), "object mesh": (0.005, 2.0), "table mesh": (0.1, 10.0)}
"""Accepted largest bounding-box side [m] of the meshes a GRAB sequence names: metres, as GRAB
ships them; a millimetre mesh is 1000 times larger and refused by name."""


def _mesh_vertices(mesh_path: Path, what: str, where: str) -> np.ndarray:
    """The vertices [m] of a mesh the sequence names, checked to be in metres."""
    import trimesh

    try:
        v = np.asarray(trimesh.load(mesh_path, force="mesh", process=False).vertices, np.float64)
        extent = float(np.ptp(v, axis=0).max())
    except Exception as exc:
        raise ReferenceError(f"{where}: cannot read the {what} {mesh_path} ({exc})") from None
    lo, hi = MESH_SIZES_M[what]
    if not lo <= extent <= hi:
        hint = " (millimetres? GRAB meshes are in metres)" if lo <= extent * 0.001 <= hi else ""
        raise ReferenceError(f"{where}: the {what} {mesh_path} is {extent:.4g} across, outside [{lo}, {hi}] m{hint}")
    return v


def _table_top(seq: GrabSequence, grab_root: Path | None) -> float:
    """Table-top height [m] in GRAB's world: the top of the posed table mesh when it can
    be read, else the height of the table's origin. The fallback assumes the table mesh's
    origin lies on its top face, which we have not checked: pass ``grab_root`` so the mesh
    is used."""
    if seq.table_transl is None:
        return 0.0
    if seq.table_mesh and grab_root is not None and (grab_root / seq.table_mesh).is_file():
        v = _mesh_vertices(grab_root / seq.table_mesh, "table mesh", str(seq.path))
        q = axis_angle_to_quat(seq.table_orient[0])
        return float((quat_rotate(q, v) + seq.table_transl[0]).max(axis=0)[2])
    return float(seq.table_transl[0, 2])


def load_grab(
    path: str | Path,
    *,
    mano_model_dir: str | Path | None = None,
    grab_root: str | Path | None = None,
    side: str = "right",
    object_map: Mapping[str, str] | None = None,
    fps: float = CONTROL_FPS,
    unit: str = "auto",
    source_fps: float | None = None,
) -> Reference:
    """A GRAB sequence as a reference at ``fps`` (120 Hz resampled, default 30 Hz).

    Args:
        mano_model_dir: folder with ``MANO_RIGHT.pkl`` / ``MANO_LEFT.pkl`` (required; see
            :mod:`dexplore.data.loaders.mano`).
        grab_root: GRAB root folder, for the subject hand templates, object and table meshes
            (default ``path.parents[2]``: the folder above ``grab/sN/``).
        side: which hand to take.
        object_map: GRAB object name -> library name or mesh path; unmapped objects use the
            GRAB mesh ``<grab_root>/<object_mesh>`` (checked to be in metres).
        unit, source_fps: the file's translation unit and frame rate (:func:`read_grab`).
    """
    seq = read_grab(path, unit=unit, source_fps=source_fps)
    where = str(seq.path)
    if side not in seq.hands:
        raise ReferenceError(f"{where}: no {side} hand in this GRAB file (has {sorted(seq.hands)})")
    model_file = mano_model_file(mano_model_dir, side, where)
    root = Path(grab_root) if grab_root is not None else seq.path.resolve().parents[2]
    hand = seq.hands[side]
    v_template = None
    if hand.get("vtemp"):
        vt = root / str(hand["vtemp"])
        if not vt.is_file():
            raise ReferenceError(f"{where}: subject hand template {vt} not found (set grab_root=)")
        v_template = _mesh_vertices(vt, "subject hand template", where)
        if len(v_template) != 778:
            raise ReferenceError(f"{where}: the subject hand template {vt} has {len(v_template)} vertices, MANO has 778")
    keypoints, rotations = mano_forward(
        model_file, side, hand["global_orient"], hand["hand_pose"], hand["transl"], v_template=v_template,
        num_pca_comps=hand["num_pca_comps"],
    )
    if object_map and seq.obj_name in object_map:
        object_id = object_map[seq.obj_name]
    else:
        mesh = root / seq.object_mesh
        if not seq.object_mesh or not mesh.is_file():
            raise ReferenceError(f"{where}: object mesh {mesh} not found (set grab_root= or object_map=)")
        _mesh_vertices(mesh, "object mesh", where)
        object_id = str(mesh.resolve())
    top = _table_top(seq, root)
    shift = np.array([0.0, 0.0, top])
    ref = Reference(
        name=seq.path.stem,
        keypoints=keypoints - shift,
        joint_rotations=rotations,
        object_pos=seq.object_transl - shift,
        object_quat=axis_angle_to_quat(seq.object_orient),
        object_id=object_id,
        fps=seq.framerate,
        side=side,
        meta={"source": "GRAB", "file": str(seq.path), "obj_name": seq.obj_name, "table_top": top,
              "unit_scale": seq.unit_scale, "hand_pose": "axis-angle" if hand["num_pca_comps"] is None else "pca"},
    )
    return resample(ref, fps)
