"""References against the robot hand's side.

A reference of the other hand (``Reference.side`` != ``HandSpec.side``) is refused unless
``EnvConfig.mirror_references`` asks for it to be mirrored (:func:`dexplore.data.mirror`:
keypoints, joint rotations, object pose). A mirrored reference (``meta["mirrored"]`` true,
whether mirrored here or in the file) shows its object reflected across the object's own x-z
plane, so the env loads that object mirrored (:func:`dexplore.assets.objects.mirrored_object`)
under the key :func:`object_key` gives it.

A user mesh's object frame is its volume centroid (``dexplore.assets.meshes``) while the
reference's object poses are about the mesh file's origin (FORMAT.md): :func:`to_object_frame`
moves the poses, never the mesh silently.
"""

from __future__ import annotations

from dexplore.assets.objects import MIRRORED_SUFFIX, load_object, mirrored_object
from dexplore.data.object_meshes import reference_object_path
from dexplore.data.processing import mirror

from .config import EnvConfigError

__all__ = ["object_key", "match_hand_side", "load_env_object", "to_object_frame"]


def object_key(ref) -> str:
    """The env's name of a reference's object: its ``object_id`` (a relative mesh path joined to
    the reference file's folder), marked when the reference is mirrored."""
    return reference_object_path(ref) + (MIRRORED_SUFFIX if ref.meta.get("mirrored", False) else "")


def match_hand_side(refs: list, side: str, mirror_references: bool) -> list:
    """``refs`` with every other-side reference mirrored onto ``side`` when
    ``mirror_references``; otherwise an :class:`EnvConfigError` naming the first of them."""
    other = [r for r in refs if r.side != side]
    if other and not mirror_references:
        r = other[0]
        raise EnvConfigError(
            f"{r.source or r.name}: a {r.side}-hand reference ({len(other)} of {len(refs)} in the corpus) cannot drive a "
            f"{side} robot hand; mirror them with --mirror-references (EnvConfig.mirror_references: keypoints, "
            f"rotations, object pose and mesh reflected) or use a {r.side} hand")
    return [mirror(r) if r.side != side else r for r in refs]


def load_env_object(key: str, repair: str = "none"):
    """The ``ObjectAsset`` of an :func:`object_key`: the object, reflected for a mirrored key;
    ``repair`` (``EnvConfig.object_mesh_repair``) for user meshes that are not watertight."""
    if key.endswith(MIRRORED_SUFFIX):
        return mirrored_object(load_object(key[: -len(MIRRORED_SUFFIX)], repair=repair))
    return load_object(key, repair=repair)


def to_object_frame(ref, asset):
    """``ref`` with its object poses moved from the mesh file's origin to the object frame the
    sim uses (the volume centroid): p' = p - R file_origin, the rotation unchanged. A reference
    of a library object (file_origin 0) comes back as is; a moved one says so in
    ``meta["object_frame_shift"]`` [m, file frame]."""
    import numpy as np

    from dexplore.data.rotations import quat_rotate

    off = np.asarray(asset.file_origin, np.float64)
    if not np.any(off):
        return ref
    q = np.asarray(ref.object_quat, np.float64)
    pos = np.asarray(ref.object_pos, np.float64) - quat_rotate(q, np.broadcast_to(off, q.shape[:-1] + (3,)))
    return ref.replace(object_pos=pos, meta={**ref.meta, "object_frame_shift": [float(v) for v in -off]})
