"""The vision student's model inputs for one robot, from a depth image and the robot's readings,
with the env's own kernels on the CPU (so a deployed student sees what it saw in training):

1. `dexplore_kernels.depth.depth_to_points`: every kept pixel back-projected with the camera's
   intrinsics and pose, no added noise (the real camera brings its own);
2. `dexplore_kernels.points.farthest_points`: N points (farthest-point sampling from the first
   kept pixel in row-major order, as `WorldCamera`), then `points_to_root` into the manifest's
   points frame;
3. `dexplore_kernels.student_proprio`: the proprioception row with its history, the onset
   flag of the reference's current frame, and the keypoint-to-cloud vectors;
4. the goal groups: columns of the teacher's observation row (`TeacherObserver`; its goal
   blocks depend on the reference and the palm pose only, so the privileged inputs it is
   given here are placeholders).

Buffers are allocated once per goal."""

from __future__ import annotations

import numpy as np
import warp as wp

import dexplore_kernels as dk
import dexplore_kernels.depth as dkd
import dexplore_kernels.points as dkp

from .observer import TeacherObserver

__all__ = ["StudentObserver"]


class StudentObserver:
    """Inputs of a student export (``manifest``) tracking ``reference`` with ``hand``;
    ``intrinsics`` (fx, fy, cx, cy) [px] of the (H, W) = ``image_size`` depth image."""

    def __init__(self, manifest: dict, hand, reference, intrinsics, image_size, object_asset=None):
        to, o = manifest["teacher_observation"], manifest["observation"]
        self.teacher = TeacherObserver(hand, reference, to["horizons"], to["heading_only"], to["surface_max_dist_m"],
                                       to["ref_contact_dist_m"], manifest["control"]["rate_hz"], object_asset)
        self.length = self.teacher.length
        self.goal_cols = np.concatenate([np.asarray(g["teacher_columns"], np.int64) for g in o["goal_groups"]])
        self.history, self.frame_kind = int(o["history"]), o["points_frame"]
        self.intrinsics = tuple(float(x) for x in intrinsics)
        h, w = image_size
        n, K, B = int(o["num_points"]), len(manifest["hand"]["keypoints"]), len(manifest["hand"]["contact_bodies"])
        J, C = len(manifest["hand"]["finger_joints"]), int(manifest["action"]["size"])
        self._body = np.zeros((B, 7), np.float32)
        self._zeros = {"qd": np.zeros(J), "v6": np.zeros(6), "c": np.zeros(B)}
        with wp.ScopedDevice("cpu"):
            f32 = lambda *shape, dtype=float: wp.zeros(shape, dtype=dtype)
            self.depth = f32(1, h, w)
            self.shape_index = wp.zeros((1, h, w), dtype=wp.uint32)
            # segmentation value s (1 object, 2 hand) is written as shape s - 1; 0 wraps to "no shape"
            self.shape_label = wp.array(np.array([dkd.LABEL_OBJECT, dkd.LABEL_HAND], np.int32), dtype=wp.int32)
            self.cam_pose = f32(1, dtype=wp.transform)
            self.noise_frame = wp.zeros(1, dtype=wp.int32)
            self.cand_points, self.cand_label = f32(1, h * w, dtype=wp.vec3), wp.zeros((1, h * w), dtype=wp.int32)
            self.dist, self.start = f32(1, h * w), wp.zeros(1, dtype=wp.int32)
            self.points_world, self.points = f32(1, n, dtype=wp.vec3), f32(1, n, dtype=wp.vec3)
            self.label, self.count = wp.zeros((1, n), dtype=wp.int32), wp.zeros(1, dtype=wp.int32)
            self.root_pose = f32(1, dtype=wp.transform)
            self.joint_q, self.prev_action = f32(1, J), f32(1, C)
            self.keypoints = f32(1, K, dtype=wp.vec3)
            self.reset = wp.zeros(1, dtype=wp.int32)
            self.proprio = f32(1, int(o["proprio_size"]))
            self.point_mask = wp.zeros((1, n), dtype=wp.bool)
        self._np = {name: getattr(self, name).numpy().reshape(-1) for name in (
            "depth", "shape_index", "cam_pose", "cand_points", "cand_label", "root_pose", "joint_q", "prev_action",
            "keypoints", "reset")}  # CPU arrays: writable zero-copy views
        self._started = False

    def points_from_depth(self, depth: np.ndarray, segmentation: np.ndarray | None, cam_pose: np.ndarray,
                          wrist_pose: np.ndarray, min_height: float) -> None:
        """Fill the cloud (``points``, ``label``, ``count``) from a checked depth image (H, W) [m];
        ``segmentation`` (H, W) 0 drop / 1 object / 2 hand, or None: every pixel with a return
        whose point lies above ``min_height`` [m, world z] is kept (as object)."""
        v = self._np
        v["depth"][:] = depth.ravel()
        seg = np.ones(depth.size, np.int64) if segmentation is None else segmentation.ravel().astype(np.int64)
        v["shape_index"][:] = (seg - 1).astype(np.uint32)  # 0 -> 0xFFFFFFFF: no shape, dropped
        v["cam_pose"][:] = cam_pose
        v["root_pose"][:] = wrist_pose
        with wp.ScopedDevice("cpu"):
            dkd.depth_to_points(self.depth, self.shape_index, self.shape_label, self.cam_pose, self.intrinsics, 0.0, 0,
                                self.noise_frame, self.cand_points, self.cand_label)
            if segmentation is None:
                low = v["cand_points"].reshape(-1, 3)[:, 2] <= min_height
                v["cand_label"][low] = dkd.LABEL_EMPTY
            dkp.farthest_points(self.cand_points, self.cand_label, self.start, self.dist, self.points_world,
                                self.label, self.count)
            if self.frame_kind == "world":
                wp.copy(self.points, self.points_world)
            else:
                dkp.points_to_root(self.points_world, self.label, self.root_pose, self.frame_kind == "heading",
                                   self.points)

    def observe(self, frame: int, start: bool, joint_q, prev_action, keypoints, wrist_pose) -> dict:
        """The model's observation inputs after `points_from_depth`: proprio (1, Dp), points
        (1, N, 3), point_mask (1, N) float 0/1, goals (1, G) (float32 copies). ``start``: the
        episode's first step (every history slot is the current state)."""
        t = self.teacher
        obs = t.observe(frame, joint_q, self._zeros["qd"], prev_action, keypoints,
                        np.broadcast_to(np.asarray(wrist_pose, np.float32), self._body.shape), wrist_pose,
                        self._zeros["v6"], wrist_pose, self._zeros["v6"], self._zeros["c"])
        v = self._np
        v["joint_q"][:], v["prev_action"][:], v["keypoints"][:] = joint_q, prev_action, np.ravel(keypoints)
        v["root_pose"][:] = wrist_pose
        v["reset"][0] = int(start or not self._started)
        self._started = True
        with wp.ScopedDevice("cpu"):
            dk.student_proprio(self.root_pose, self.joint_q, self.prev_action, self.keypoints, self.points, self.label,
                               self.count, t.bank.arrays.manip, t.seq, t.frame, self.reset, self.history,
                               self.proprio, self.point_mask, points_frame=self.frame_kind, advance=True)
        return {"proprio": self.proprio.numpy().copy(), "points": self.points.numpy().reshape(1, -1, 3).copy(),
                "point_mask": self.point_mask.numpy().astype(np.float32),
                "goals": obs[:, self.goal_cols].astype(np.float32)}

    def cloud_world(self) -> tuple[np.ndarray, np.ndarray]:
        """The last cloud in the world frame (N, 3) [m] and its labels (N,) (0 empty, 1 object, 2 hand)."""
        return self.points_world.numpy().reshape(-1, 3).copy(), self.label.numpy()[0].copy()
