"""Kinematic replay of a MoCap reference: a :class:`Rollout` with no robot bodies whose
object follows the reference (``dexplore-view --corpus``)."""

from __future__ import annotations

import numpy as np

from dexplore.viewer.geometry import SceneGeometry
from dexplore.viewer.rollout import Rollout

__all__ = ["rollout_from_reference"]


def rollout_from_reference(ref, object_mesh=None) -> Rollout:
    """Rollout (B = 0 bodies, J = 0 joints) replaying ``ref`` (a ``dexplore.data.Reference``:
    ``keypoints`` (T, 21, 3) [m], ``object_pos`` (T, 3), ``object_quat`` (T, 4) xyzw, ``fps``).

    Args:
        object_mesh: (vertices, faces) in the object frame; default: the library object
            ``ref.object_id`` (``dexplore.assets.load_object``).
    """
    if object_mesh is None:
        from dexplore.assets.objects import load_object
        from dexplore.data.object_meshes import reference_object_path

        tm = load_object(reference_object_path(ref)).mesh
        object_mesh = (np.asarray(tm.vertices), np.asarray(tm.faces))
    pose = np.concatenate([ref.object_pos, ref.object_quat], axis=1).astype(np.float32)
    T = pose.shape[0]
    geom = SceneGeometry((), (np.asarray(object_mesh[0], np.float32), np.asarray(object_mesh[1], np.int32)))
    return Rollout(
        sequence_name=ref.name, hand_name="mano", object_name=str(ref.object_id), fps=float(ref.fps),
        body_names=(), body_pose=np.zeros((T, 0, 7), np.float32), joint_q=np.zeros((T, 0), np.float32),
        object_pose=pose, ref_keypoints=ref.keypoints, ref_object_pose=pose,
        contacts=np.zeros((T, 0), bool), geometry=geom).validate(f"reference {ref.name!r}")
