"""The vision student's ``keypoint_cloud`` block in a real env, for every `CameraConfig.frame`:
each robot keypoint's vector to its nearest cloud point, searched in one frame and expressed in
the cloud's frame, against a NumPy oracle from the world-frame cloud, the world keypoints and
the palm root's pose (which here is moved and rotated away from the world frame)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from deploy_helpers import eval_env, tiny_config

from dexplore.data.rotations import quat_to_matrix
from dexplore.env.student_obs import StudentObsConfig, StudentObservation


@pytest.fixture(scope="module")
def env():
    env, _ = eval_env(tiny_config(), [0, 1])
    return env


def _frame_rotation(quat_xyzw: np.ndarray, frame: str) -> np.ndarray:
    """Frame -> world rotation matrix of the cloud's frame."""
    if frame == "world":
        return np.eye(3)
    R = quat_to_matrix(quat_xyzw.astype(np.float64))
    if frame == "heading":
        yaw = np.arctan2(R[1, 0], R[0, 0])
        R = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    return R


@pytest.mark.parametrize("frame", ["root", "heading", "world"])
def test_keypoint_cloud_is_in_the_clouds_frame(env, frame):
    cfg = StudentObsConfig(camera=dataclasses.replace(StudentObsConfig().camera, frame=frame))
    sobs = StudentObservation(env, cfg, goals=("wrist",), seed=1)
    sobs.reset()
    root = env.root_pose.numpy().astype(np.float64)
    # the root frame is far from the world frame: a frame mix-up cannot hide
    assert np.linalg.norm(root[:, :3], axis=1).min() > 0.1
    assert (2 * np.arccos(np.minimum(np.abs(root[:, 6]), 1.0))).min() > 0.5
    pw = sobs.camera.points_world.numpy().astype(np.float64)
    label = sobs.camera.point_label.numpy()
    kp = env.world.keypoints.numpy().astype(np.float64)
    start, size = {n: (s, k) for n, s, k in sobs.layout}["keypoint_cloud"]
    got = sobs.proprio.numpy()[:, start:start + size].reshape(env.num_envs, -1, 3)
    pts = sobs.points.numpy()
    for w in range(env.num_envs):
        ok = label[w] != 0
        assert ok.sum() > 10
        R = _frame_rotation(root[w, 3:], frame)
        t = np.zeros(3) if frame == "world" else root[w, :3]
        np.testing.assert_allclose(pts[w][ok], (pw[w][ok] - t) @ R, atol=1e-5)  # the cloud's frame
        d = pw[w][ok][None] - kp[w][:, None]  # (K, M) keypoint -> point, world
        nearest = d[np.arange(len(kp[w])), np.argmin((d ** 2).sum(-1), 1)]
        want = nearest @ R  # the same vectors in the cloud's frame
        np.testing.assert_allclose(got[w], want, atol=1e-5)
        # keypoint + vector is a cloud point, both in the cloud's frame
        tip = (kp[w] - t) @ R + got[w]
        assert np.abs(tip[:, None] - pts[w][ok][None]).max(-1).min(1).max() < 1e-5
