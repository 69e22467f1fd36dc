"""Record rollouts of chosen worlds from a :class:`dexplore.sim.HandObjectWorld`.

Each :meth:`RolloutRecorder.record` call copies the read-outs of the chosen worlds to the
host (a few small device-to-host copies of contiguous row slices; on CPU a NumPy copy). It
is meant to run between env steps, never inside the simulator's step or its CUDA graph.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from dexplore.viewer.geometry import SceneGeometry, geometry_from_model
from dexplore.viewer.rollout import Rollout

__all__ = ["RolloutRecorder", "host_rows"]


def host_rows(x, ids: Sequence[int]) -> np.ndarray:
    """Rows ``ids`` of a world-major array (Warp array, torch tensor or NumPy) as a new
    host float32/int NumPy array of shape (len(ids), ...). Copies only those rows."""
    if hasattr(x, "detach"):                           # torch
        return x.detach()[list(ids)].cpu().numpy().copy()
    if hasattr(x, "numpy") and hasattr(x, "ptr"):     # warp: a[i] is a view of row i
        return np.stack([np.array(x[int(i)].numpy(), copy=True) for i in ids])
    return np.array(np.asarray(x)[list(ids)], copy=True)


class RolloutRecorder:
    """Collects frames of ``world_ids`` of ``world`` (every hand body, not only the contact
    bodies, so the whole hand can be drawn).

    Args:
        world: a built ``HandObjectWorld``.
        world_ids: worlds to record (keep it to a few).
        hand_name, sequence_names: labels (``sequence_names[i]`` for ``world_ids[i]``).
        fps: frame rate [Hz]; default ``1 / world.cfg.control_dt``.
    """

    def __init__(self, world, world_ids: Sequence[int], hand_name: str = "",
                 sequence_names: Sequence[str] | None = None, fps: float | None = None):
        self.world = world
        self.world_ids = [int(w) for w in world_ids]
        L, model = world.layout, world.model
        self._nb = L.bodies_per_world
        self.hand_bodies = [b for b in range(self._nb) if b != L.object_body]
        """Local body indices of the drawn hand bodies."""
        self.body_names = tuple(model.body_label[b].rsplit("/", 1)[-1] for b in self.hand_bodies)
        col = {b: i for i, b in enumerate(self.hand_bodies)}
        self._contact_cols = np.array([col[int(b)] for b in L.contact_bodies], np.int64)
        self.hand_name = hand_name or getattr(world.hand, "name", "hand")
        self.sequence_names = list(sequence_names or [f"world{w}" for w in self.world_ids])
        self.fps = float(fps or 1.0 / world.cfg.control_dt)
        self._geometry: dict[int, SceneGeometry] = {}
        self.clear()

    def clear(self) -> None:
        self.frames: list[dict[str, np.ndarray]] = []

    def geometry(self, w: int) -> SceneGeometry:
        """Meshes of world ``w``: hand collision shapes and the (scaled) object mesh."""
        if w not in self._geometry:
            world, L = self.world, self.world.layout
            asset = world.objects[int(world.object_index[w])]
            scale = float(world.object_scale.numpy()[w])
            mesh = (np.asarray(asset.mesh.vertices) * scale, np.asarray(asset.mesh.faces))
            base = w * self._nb
            self._geometry[w] = geometry_from_model(
                world.model, [base + b for b in self.hand_bodies], base + L.object_body, mesh)
        return self._geometry[w]

    def capture(self, ref_keypoints=None, ref_object_pose=None, reward_terms=None,
                scope_envelopes=None) -> dict[str, np.ndarray]:
        """Host copies of this step's read-outs for the recorded worlds (leading axis =
        ``world_ids``). Optional extras are world-major (N, ...) arrays of the env."""
        world, ids, nb = self.world, self.world_ids, self._nb
        bq = world.state.body_q
        body = np.stack([np.array(bq[w * nb:(w + 1) * nb].numpy(), copy=True) for w in ids])
        body = body.reshape(len(ids), nb, 7)[:, self.hand_bodies]
        contacts = np.zeros((len(ids), len(self.hand_bodies)), bool)
        contacts[:, self._contact_cols] = host_rows(world.contacts, ids) != 0
        obj = host_rows(world.object_pose, ids)
        frame = {"body_pose": body, "joint_q": host_rows(world.joint_q, ids), "object_pose": obj,
                 "contacts": contacts}
        wrist = body[:, [0], :3]
        frame["ref_keypoints"] = (host_rows(ref_keypoints, ids).reshape(len(ids), 21, 3)
                                  if ref_keypoints is not None else np.repeat(wrist, 21, axis=1))
        frame["ref_object_pose"] = host_rows(ref_object_pose, ids) if ref_object_pose is not None else obj
        for key, x in (("reward_terms", reward_terms), ("scope_envelopes", scope_envelopes)):
            frame[key] = host_rows(x, ids) if x is not None else np.zeros((len(ids), 0), np.float32)
        return frame

    def record(self, **extras) -> None:
        """Append one frame (:meth:`capture`'s arguments)."""
        self.frames.append(self.capture(**extras))

    def rollouts(self, reward_names: Sequence[str] = (), scope_names: Sequence[str] = (),
                 frames: list[dict[str, np.ndarray]] | None = None) -> list[Rollout]:
        """One validated :class:`Rollout` per recorded world, from the frames so far."""
        frames = self.frames if frames is None else frames
        if not frames:
            return []
        stacked = {k: np.stack([f[k] for f in frames], axis=1) for k in frames[0]}
        out = []
        for i, w in enumerate(self.world_ids):
            obj = self.world.objects[int(self.world.object_index[w])]
            out.append(Rollout(
                sequence_name=self.sequence_names[i], hand_name=self.hand_name,
                object_name=getattr(obj, "name", "object"), fps=self.fps,
                body_names=self.body_names, joint_names=tuple(self.world.finger_names),
                reward_names=tuple(reward_names), scope_names=tuple(scope_names),
                world_index=w, geometry=self.geometry(w),
                **{k: v[i] for k, v in stacked.items()}).validate(f"world {w}"))
        return out
