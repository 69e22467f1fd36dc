"""The teacher's observation row for one robot, assembled from sensor readings with the env's
own kernels (`dexplore_kernels.surface_vectors`, `build_observations`) on the CPU, so a
deployed teacher sees what it saw in training. Buffers are allocated once per goal."""

from __future__ import annotations

import numpy as np
import warp as wp

import dexplore_kernels as dk

__all__ = ["TeacherObserver"]


class TeacherObserver:
    """Observation rows (1, O) float32 of ``hand`` tracking ``reference`` (a
    `dexplore.data.Reference`), with the run's ``horizons``, ``heading_only`` and D / C_hat
    distances [m]; ``fps`` the control rate [Hz] (the reference is resampled to it)."""

    def __init__(self, hand, reference, horizons, heading_only: bool, surface_max_dist: float,
                 ref_contact_dist: float, fps: float, object_asset=None):
        from dexplore.assets.objects import load_object
        from dexplore.env import hand_points as hp
        from dexplore.env.reference_bank import build_reference_bank

        self.device = "cpu"
        obj = object_asset or load_object(reference.object_id)
        self.surface_max_dist, self.heading_only = float(surface_max_dist), bool(heading_only)
        with wp.ScopedDevice(self.device):
            self.mesh = wp.Mesh(points=wp.array(np.asarray(obj.mesh.vertices, np.float32), dtype=wp.vec3),
                                indices=wp.array(np.asarray(obj.mesh.faces, np.int32).ravel(), dtype=wp.int32))
            self.bank = build_reference_bank([reference], [reference.object_id], [self.mesh], hand, fps,
                                             ref_contact_dist, surface_max_dist, self.device)
            self.kmap = hp.keypoint_map(hand, self.device)
            points = hp.surface_points(hand)
            kp = {k.name for k in hand.tracked_keypoints}
            self.extra_bodies = [list(hand.contact_bodies).index(p.body) for p in points if p.name not in kp]
            K, P, B, J = len(hand.tracked_keypoints), len(points), len(hand.contact_bodies), hand.num_finger_dofs
            self.length = int(self.bank.lengths[0])
            f32 = lambda *shape, dtype=float: wp.zeros(shape, dtype=dtype)
            self.joint_q, self.joint_qd = f32(1, J), f32(1, J)
            self.prev_action = f32(1, hand.num_actions)
            self.keypoints = f32(1, K, dtype=wp.vec3)
            self.root_pose, self.root_vel = f32(1, dtype=wp.transform), f32(1, dtype=wp.spatial_vector)
            self.obj_pose, self.obj_vel = f32(1, dtype=wp.transform), f32(1, dtype=wp.spatial_vector)
            self.points = f32(1, P, dtype=wp.vec3)
            self.surf_vec, self.surf_dist = f32(1, P, dtype=wp.vec3), f32(1, P)
            self.contact = f32(1, B)
            self.seq, self.frame = wp.zeros(1, dtype=wp.int32), wp.zeros(1, dtype=wp.int32)
            self.obj_index = wp.zeros(1, dtype=wp.int32)
            self.mesh_ids = wp.array([self.mesh.id], dtype=wp.uint64)
            self.obj_scale = wp.ones(1, dtype=float)
            self.horizons = wp.array(np.asarray(horizons, np.int32), dtype=wp.int32)
            layout = hp.observation_layout(hand, horizons)
            self.obs = f32(1, layout[-1][1] + layout[-1][2])
        self._np = {name: getattr(self, name).numpy().reshape(-1) for name in (
            "joint_q", "joint_qd", "prev_action", "keypoints", "root_pose", "root_vel", "obj_pose", "obj_vel",
            "points", "contact", "frame")}  # CPU arrays: writable zero-copy views

    def observe(self, frame: int, joint_q, joint_qd, prev_action, keypoints, body_pose, wrist_pose, wrist_vel,
                object_pose, object_vel, contacts) -> np.ndarray:
        """The observation row (1, O) at reference ``frame`` (clamped to the sequence) from
        arrays of the shapes `Controller` checks. The returned array is overwritten next call."""
        v = self._np
        v["joint_q"][:], v["joint_qd"][:], v["prev_action"][:] = joint_q, joint_qd, prev_action
        v["keypoints"][:] = np.ravel(keypoints)
        k = len(v["keypoints"])
        v["points"][:k] = v["keypoints"]
        v["points"][k:] = np.asarray(body_pose)[self.extra_bodies, :3].ravel()
        v["root_pose"][:], v["root_vel"][:] = wrist_pose, wrist_vel
        v["obj_pose"][:], v["obj_vel"][:] = object_pose, object_vel
        v["contact"][:] = contacts
        v["frame"][0] = min(max(int(frame), 0), self.length - 1)
        with wp.ScopedDevice(self.device):
            dk.surface_vectors(self.points, self.obj_index, self.mesh_ids, self.obj_pose, self.obj_scale,
                               self.surface_max_dist, self.surf_vec, self.surf_dist)
            dk.build_observations(self.joint_q, self.joint_qd, self.prev_action, self.keypoints, self.root_pose,
                                  self.root_vel, self.obj_pose, self.obj_vel, self.surf_vec, self.contact, self.seq,
                                  self.frame, self.bank.arrays, self.kmap, self.horizons, self.obs,
                                  heading_only=self.heading_only)
        return self.obs.numpy()
