"""GRAB sequences (``grab/sN/<object>_<intent>_<n>.npz``) -> :class:`Reference`.

A GRAB file stores its groups as 0-d object arrays (pickled dicts, FACTS.md 5.1), so it is
read with ``allow_pickle=True``: load only files from the GRAB release you trust. Top-level
keys used: ``framerate`` (120), ``n_frames``, ``n_comps`` (hand PCA count), ``obj_name``,
``rhand`` / ``lhand`` (``params``: ``global_orient`` (T, 3), ``hand_pose`` (T, n_comps),
``transl`` (T, 3); ``vtemp``: subject hand template mesh path), ``object`` (``params``:
``global_orient`` (T, 3) axis-angle, ``transl`` (T, 3); ``object_mesh``: mesh path),
``table`` (``params`` as object; ``table_mesh``). Paths are relative to the GRAB root.

GRAB's floor is z = 0; the reference is shifted down so the table top is z = 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from dexplore.data.loaders.mano import mano_forward, mano_model_file
from dexplore.data.processing import CONTROL_FPS, resample
from dexplore.data.reference import Reference, ReferenceError
from dexplore.data.rotations import axis_angle_to_quat, quat_rotate

__all__ = ["GrabSequence", "read_grab", "load_grab"]


@dataclass(frozen=True, eq=False)
class GrabSequence:
    """The parts of a GRAB file the loader uses (units as stored: m, rad, Hz)."""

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
    """"right"/"left" -> {"global_orient" (T,3), "hand_pose" (T,n_comps), "transl" (T,3), "vtemp": str | None}."""


def _item(data, key: str, where: str):
    if key not in data:
        raise ReferenceError(f"{where}: GRAB file lacks key {key!r}")
    v = data[key]
    return v.item() if isinstance(v, np.ndarray) and v.dtype == object and v.ndim == 0 else (v.item() if getattr(v, "ndim", 1) == 0 else v)


def _params(group: Mapping, name: str, keys: tuple[str, ...], t: int, where: str) -> dict[str, np.ndarray]:
    try:
        params = group["params"]
        out = {k: np.asarray(params[k], np.float64) for k in keys}
    except (KeyError, TypeError) as exc:
        raise ReferenceError(f"{where}: GRAB group {name!r} lacks params {exc}") from None
    for k, v in out.items():
        if v.ndim != 2 or v.shape[0] != t:
            raise ReferenceError(f"{where}: {name}.params.{k} has shape {v.shape}, expected ({t}, n)")
    return out


def read_grab(path: str | Path) -> GrabSequence:
    """Parse a GRAB sequence file (no MANO needed); raises :class:`ReferenceError`."""
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise ReferenceError(f"{where}: no such file")
    try:
        with np.load(path, allow_pickle=True) as data:  # GRAB's own format: pickled dicts
            raw = {k: _item(data, k, where) for k in data.files}
    except ReferenceError:
        raise
    except Exception as exc:  # zip, pickle and decode errors all mean a broken file
        raise ReferenceError(f"{where}: cannot read GRAB file (truncated or corrupt?): {exc}") from None
    for key in ("framerate", "n_frames", "obj_name", "object"):
        if key not in raw:
            raise ReferenceError(f"{where}: GRAB file lacks key {key!r}")
    fps = float(raw["framerate"])
    if not fps > 0:
        raise ReferenceError(f"{where}: framerate must be > 0, got {raw['framerate']!r}")
    t = int(raw["n_frames"])
    if t <= 0:
        raise ReferenceError(f"{where}: n_frames must be > 0, got {t}")
    obj = _params(raw["object"], "object", ("global_orient", "transl"), t, where)
    table = raw.get("table")
    tp = _params(table, "table", ("global_orient", "transl"), t, where) if isinstance(table, Mapping) else None
    hands = {}
    for side, key in (("right", "rhand"), ("left", "lhand")):
        if isinstance(raw.get(key), Mapping):
            hp = _params(raw[key], key, ("global_orient", "hand_pose", "transl"), t, where)
            hp["vtemp"] = raw[key].get("vtemp")
            hands[side] = hp
    return GrabSequence(
        path=path,
        obj_name=str(raw["obj_name"]),
        framerate=fps,
        n_frames=t,
        n_comps=int(raw.get("n_comps", 24)),
        object_orient=obj["global_orient"],
        object_transl=obj["transl"],
        object_mesh=str(raw["object"].get("object_mesh", "")),
        table_orient=None if tp is None else tp["global_orient"],
        table_transl=None if tp is None else tp["transl"],
        table_mesh=None if tp is None else (str(table.get("table_mesh")) if table.get("table_mesh") else None),
        hands=hands,
    )


def _table_top(seq: GrabSequence, grab_root: Path | None) -> float:
    """Table-top height [m] in GRAB's world: the top of the posed table mesh when it can
    be read, else the height of the table's origin. The fallback assumes the table mesh's
    origin lies on its top face, which we have not checked: pass ``grab_root`` so the mesh
    is used."""
    if seq.table_transl is None:
        return 0.0
    if seq.table_mesh and grab_root is not None and (grab_root / seq.table_mesh).is_file():
        import trimesh

        v = np.asarray(trimesh.load(grab_root / seq.table_mesh, force="mesh").vertices)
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
) -> Reference:
    """A GRAB sequence as a reference at ``fps`` (120 Hz resampled, default 30 Hz).

    Args:
        mano_model_dir: folder with ``MANO_RIGHT.pkl`` / ``MANO_LEFT.pkl`` (required; see
            :mod:`dexplore.data.loaders.mano`).
        grab_root: GRAB root folder, for the subject hand templates, object and table meshes
            (default ``path.parents[2]``: the folder above ``grab/sN/``).
        side: which hand to take.
        object_map: GRAB object name -> library name or mesh path; unmapped objects use the
            GRAB mesh ``<grab_root>/<object_mesh>``.
    """
    seq = read_grab(path)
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
        import trimesh

        v_template = np.asarray(trimesh.load(vt, force="mesh", process=False).vertices)
    keypoints, rotations = mano_forward(
        model_file, side, hand["global_orient"], hand["hand_pose"], hand["transl"], v_template=v_template, num_pca_comps=seq.n_comps
    )
    if object_map and seq.obj_name in object_map:
        object_id = object_map[seq.obj_name]
    else:
        mesh = root / seq.object_mesh
        if not seq.object_mesh or not mesh.is_file():
            raise ReferenceError(f"{where}: object mesh {mesh} not found (set grab_root= or object_map=)")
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
        meta={"source": "GRAB", "file": str(seq.path), "obj_name": seq.obj_name, "table_top": top},
    )
    return resample(ref, fps)
