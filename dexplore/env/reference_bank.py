"""The corpus on the device: per-(sequence, frame) reference arrays for the kernels.

Built once when the env is made. Every sequence is resampled to the control rate and
padded to the longest one (``F_max``, the last frame repeated). Besides the MANO
keypoints and the object pose it precomputes, per frame:

- the reference wrist frame (``dexplore.assets.mano_wrist_frame``) and the robot root pose
  it implies through the hand's palm alignment (used for palm initialization);
- ``D_hat``: every MANO keypoint's vector to the nearest object surface (BVH query at the
  reference object pose) and its distance; ``C_hat``: distance below ``ref_contact_dist``;
- the manipulation flag (contact criterion V is active): a fingertip in contact or the object
  moved from its first pose;
- ``startable``: approach frames (object at its first pose, every keypoint farther than
  3 cm from the surface) from which an episode may start with the palm at the reference
  pose and the fingers at zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

import dexplore_kernels as dk
from dexplore.assets import mano_wrist_frame
from dexplore.data.processing import resample
from dexplore.data.rotations import quat_mul, quat_rotate

from .handedness import object_key

__all__ = ["ReferenceBank", "build_reference_bank"]

_TIPS = (4, 8, 12, 16, 20)


@dataclass
class ReferenceBank:
    """Host copies (NumPy) and device arrays (``arrays``: :class:`dexplore_kernels.ReferenceArrays`)."""

    names: list[str]
    object_of_seq: np.ndarray
    """(S,) int: index into the env's object list."""
    lengths: np.ndarray
    """(S,) int32 frames per sequence."""
    keypoints: np.ndarray
    """(S, F, 21, 3) float32 MANO keypoints [m]."""
    wrist_quat: np.ndarray
    """(S, F, 4) MANO wrist-frame rotation (xyzw)."""
    root_pose: np.ndarray
    """(S, F, 7) robot root pose that matches the reference palm (pos, quat xyzw)."""
    obj_pose: np.ndarray
    """(S, F, 7) object pose."""
    surf_dist: np.ndarray
    """(S, F, 21) |D_hat| [m]."""
    contact: np.ndarray
    """(S, F, 21) C_hat flags."""
    manip: np.ndarray
    """(S, F) int32."""
    startable: np.ndarray
    """(S, F) int32: approach frames an episode may start from with the palm initialization."""
    arrays: dk.ReferenceArrays
    fps: float

    @property
    def frames_max(self) -> int:
        return int(self.keypoints.shape[1])


def _pad(x: np.ndarray, f: int) -> np.ndarray:
    if len(x) == f:
        return x
    return np.concatenate([x, np.repeat(x[-1:], f - len(x), axis=0)], axis=0)


def build_reference_bank(references, object_names: list[str], meshes: list[wp.Mesh], hand, fps: float,
                         ref_contact_dist: float, max_dist: float, device) -> ReferenceBank:
    """Pack ``references`` (a sequence of :class:`dexplore.data.Reference`) for the kernels.

    Args:
        object_names: the env's object list; ``meshes[i]`` is object i's surface (object frame).
        hand: the :class:`HandSpec` (palm alignment ``mano_wrist_to_root``).
        fps: control rate [Hz]; references at other rates are resampled.
    """
    refs = [r if abs(r.fps - fps) < 1e-6 else resample(r, fps) for r in references]
    if not refs:
        raise ValueError("the corpus has no sequences")
    s, f = len(refs), max(r.num_frames for r in refs)
    align = np.asarray(hand.mano_wrist_to_root, np.float64)
    kp = np.stack([_pad(r.keypoints, f) for r in refs]).astype(np.float32)
    obj = np.stack([_pad(np.concatenate([r.object_pos, r.object_quat], -1), f) for r in refs]).astype(np.float32)
    wpos, wquat = mano_wrist_frame(kp)
    root_pos = wpos + quat_rotate(wquat, np.broadcast_to(align[:3], wpos.shape))
    root_quat = quat_mul(wquat, np.broadcast_to(align[3:], wquat.shape))
    root = np.concatenate([root_pos, root_quat], -1).astype(np.float32)
    obj_of_seq = np.array([object_names.index(object_key(r)) for r in refs])
    lengths = np.array([r.num_frames for r in refs], np.int32)

    # D_hat per sequence with its object's mesh (one launch per sequence, at build only)
    surf_vec = np.zeros((s, f, 21, 3), np.float32)
    surf_dist = np.zeros((s, f, 21), np.float32)
    with wp.ScopedDevice(device):
        for i in range(s):
            pts = wp.array(kp[i], dtype=wp.vec3)
            pose = wp.array(obj[i], dtype=wp.transform)
            vec = wp.zeros((f, 21), dtype=wp.vec3)
            dist = wp.zeros((f, 21), dtype=float)
            dk.surface_vectors_frames(pts, meshes[obj_of_seq[i]].id, pose, max_dist, vec, dist)
            surf_vec[i], surf_dist[i] = vec.numpy(), dist.numpy()
    contact = (surf_dist < ref_contact_dist).astype(np.float32)
    moved = np.linalg.norm(obj[:, :, :3] - obj[:, :1, :3], axis=-1) > 0.01
    manip = (moved | (contact[:, :, list(_TIPS)].max(-1) > 0)).astype(np.int32)
    approach = (~moved) & (surf_dist.min(-1) > 0.03)
    startable = approach.astype(np.int32)
    startable[:, 0] = 1  # frame 0 always starts with the palm initialization
    for i, n in enumerate(lengths):
        manip[i, n:] = manip[i, n - 1]
        startable[i, n:] = 0

    with wp.ScopedDevice(device):
        arrays = dk.ReferenceArrays(
            keypoints=wp.array(kp, dtype=wp.vec3),
            wrist_rot=wp.array(wquat.astype(np.float32), dtype=wp.quat),
            obj_pose=wp.array(obj, dtype=wp.transform),
            surf_vec=wp.array(surf_vec, dtype=wp.vec3),
            surf_dist=wp.array(surf_dist, dtype=float),
            contact=wp.array(contact, dtype=float),
            manip=wp.array(manip, dtype=wp.int32),
            length=wp.array(lengths, dtype=wp.int32),
        )
    arrays.validate()
    return ReferenceBank(
        names=[r.name for r in refs], object_of_seq=obj_of_seq, lengths=lengths, keypoints=kp,
        wrist_quat=wquat.astype(np.float32), root_pose=root, obj_pose=obj, surf_dist=surf_dist, contact=contact,
        manip=manip, startable=startable, arrays=arrays, fps=fps,
    )
