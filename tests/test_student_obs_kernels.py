"""The student-observation kernels (dexplore_kernels.student_obs) against NumPy oracles, on CPU:
proprioception with history shifts and resets, keypoint-to-nearest-cloud-point vectors with empty
slots and an empty cloud (in each cloud frame: root, heading, world), the column gather, and the
per-episode goal mask."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

import dexplore_kernels as dk
from dexplore.data.rotations import quat_rotate

N, J, A, K, P, H = 3, 4, 5, 2, 6, 2
DEV = "cpu"


def _rot6d(q):
    return np.concatenate([quat_rotate(q, np.array([1.0, 0, 0])), quat_rotate(q, np.array([0, 1.0, 0]))], -1)


def _inputs(rng):
    q = rng.normal(size=(N, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    pose = np.concatenate([rng.normal(size=(N, 3)), q], 1).astype(np.float32)
    pts = rng.normal(size=(N, P, 3)).astype(np.float32)
    label = rng.integers(0, 3, size=(N, P)).astype(np.int32)
    label[2] = 0  # world 2 sees nothing
    label[0, 0] = 0
    return dict(pose=pose, jq=rng.normal(size=(N, J)).astype(np.float32),
                act=rng.normal(size=(N, A)).astype(np.float32), kp=rng.normal(size=(N, K, 3)).astype(np.float32),
                pts=pts, label=label, valid=(label != 0).sum(1).astype(np.int32),
                manip=np.array([[0, 0, 1, 1], [0, 1, 1, 1]], np.int32), seq=np.array([0, 1, 1], np.int32),
                frame=np.array([1, 0, 9], np.int32))


def _oracle_slot(x, w):
    return np.concatenate([x["pose"][w, :3], _rot6d(x["pose"][w, 3:].astype(np.float64)), x["jq"][w]])


def _oracle_tail(x, w):
    onset = x["manip"][x["seq"][w], min(x["frame"][w], 3)]
    vec = np.zeros((K, 3))
    ok = x["label"][w] != 0
    for k in range(K):
        if ok.any():
            d = x["pts"][w][ok] - x["kp"][w, k]
            vec[k] = d[np.argmin((d ** 2).sum(1))]
    return np.concatenate([x["act"][w], [onset, float(not ok.any())], vec.ravel()])


def _run(x, reset, proprio, advance=True, frame="world"):
    arr = lambda a, dt=float: wp.array(a, dtype=dt, device=DEV)
    mask = wp.zeros((N, P), dtype=wp.bool, device=DEV)
    dk.student_proprio(wp.array(x["pose"], dtype=wp.transform, device=DEV), arr(x["jq"]), arr(x["act"]),
                       wp.array(x["kp"], dtype=wp.vec3, device=DEV), wp.array(x["pts"], dtype=wp.vec3, device=DEV),
                       arr(x["label"], wp.int32), arr(x["valid"], wp.int32), arr(x["manip"], wp.int32),
                       arr(x["seq"], wp.int32), arr(x["frame"], wp.int32), arr(reset, wp.int32), H, proprio, mask,
                       points_frame=frame, advance=advance)
    return proprio.numpy(), mask.numpy()


def test_proprio_history_and_nearest_points():
    rng = np.random.default_rng(0)
    layout = dk.student_layout(J, A, K, H)
    width = layout[-1][1] + layout[-1][2]
    slot = 9 + J
    assert width == (H + 1) * slot + A + 2 + 3 * K
    assert [n for n, _, _ in layout][:3] == ["h0/wrist_pos", "h0/wrist_rot", "h0/joint_pos"]
    proprio = wp.zeros((N, width), dtype=float, device=DEV)
    x0 = _inputs(rng)
    out, mask = _run(x0, np.ones(N, np.int32), proprio, advance=False)
    out = out.copy()
    for w in range(N):  # a reset fills every history slot with now
        for h in range(H + 1):
            np.testing.assert_allclose(out[w, h * slot:(h + 1) * slot], _oracle_slot(x0, w), atol=1e-5)
        np.testing.assert_allclose(out[w, (H + 1) * slot:], _oracle_tail(x0, w), atol=1e-5)
    np.testing.assert_array_equal(mask, x0["label"] != 0)
    assert out[2, -3 * K - 1] == 1.0 and np.all(out[2, -3 * K:] == 0.0)  # empty cloud: flagged, zero vectors
    x1 = _inputs(rng)
    out1, _ = _run(x1, np.array([0, 1, 0], np.int32), proprio)  # world 1 starts a new episode
    out1 = out1.copy()
    for w in (0, 2):  # one step on: slot 0 now, slot 1 the previous step, slot 2 the one before
        np.testing.assert_allclose(out1[w, :slot], _oracle_slot(x1, w), atol=1e-5)
        np.testing.assert_allclose(out1[w, slot:2 * slot], _oracle_slot(x0, w), atol=1e-5)
        np.testing.assert_allclose(out1[w, 2 * slot:3 * slot], _oracle_slot(x0, w), atol=1e-5)
    for h in range(H + 1):
        np.testing.assert_allclose(out1[1, h * slot:(h + 1) * slot], _oracle_slot(x1, 1), atol=1e-5)
    x2 = _inputs(rng)
    out2, _ = _run(x2, np.zeros(N, np.int32), proprio)
    np.testing.assert_allclose(out2[0, :slot], _oracle_slot(x2, 0), atol=1e-5)
    np.testing.assert_allclose(out2[0, slot:2 * slot], _oracle_slot(x1, 0), atol=1e-5)
    np.testing.assert_allclose(out2[0, 2 * slot:3 * slot], _oracle_slot(x0, 0), atol=1e-5)
    with pytest.raises(dk.KernelArgumentError, match="proprio"):
        _run(x2, np.zeros(N, np.int32), wp.zeros((N, width + 1), dtype=float, device=DEV))
    with pytest.raises(dk.KernelArgumentError, match="points_frame"):
        _run(x2, np.zeros(N, np.int32), proprio, frame="camera")


def _frame_of(pose, frame):
    """(origin, frame -> world rotation matrix) of the cloud's frame for a root pose (7,)."""
    if frame == "world":
        return np.zeros(3), np.eye(3)
    R = np.stack([quat_rotate(pose[3:].astype(np.float64), e) for e in np.eye(3)], 1)
    if frame == "heading":
        yaw = np.arctan2(R[1, 0], R[0, 0])
        R = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    return pose[:3].astype(np.float64), R


@pytest.mark.parametrize("frame", ["root", "heading", "world"])
def test_keypoint_cloud_vectors_are_in_the_clouds_frame(frame):
    """The cloud comes in ``frame``, the keypoints in the world: the vectors are the world
    nearest-point vectors rotated into ``frame``."""
    rng = np.random.default_rng(5)
    x = _inputs(rng)
    x["pose"][:, :3] += np.array([0.4, -0.3, 0.5], np.float32)  # the root far from the world origin
    pw = x["pts"].astype(np.float64)
    want = np.zeros((N, K, 3))
    for w in range(N):
        t, R = _frame_of(x["pose"][w], frame)
        x["pts"][w] = np.where(x["label"][w, :, None] != 0, (pw[w] - t) @ R, 0.0)
        ok = x["label"][w] != 0
        for k in range(K):
            if ok.any():
                d = pw[w][ok] - x["kp"][w, k]
                want[w, k] = d[np.argmin((d ** 2).sum(1))] @ R
    layout = dk.student_layout(J, A, K, H)
    proprio = wp.zeros((N, layout[-1][1] + layout[-1][2]), dtype=float, device=DEV)
    out, _ = _run(x, np.ones(N, np.int32), proprio, advance=False, frame=frame)
    np.testing.assert_allclose(out[:, -3 * K:].reshape(N, K, 3), want, atol=1e-5)
    assert np.abs(want[:2]).max() > 0.1 and not want[2].any()  # world 2 sees nothing


def test_gather_and_goal_mask():
    rng = np.random.default_rng(1)
    src = rng.normal(size=(N, 7)).astype(np.float32)
    cols = np.array([6, 0, 3, 3], np.int32)
    dst = wp.zeros((N, 4), dtype=float, device=DEV)
    dk.gather_columns(wp.array(src, device=DEV), wp.array(cols, dtype=wp.int32, device=DEV), dst)
    np.testing.assert_array_equal(dst.numpy(), src[:, cols])
    n = 2000
    counter = wp.zeros(1, dtype=wp.int32, device=DEV)
    mask = wp.zeros((n, 3), dtype=wp.bool, device=DEV)
    prob = wp.array(np.array([1.0, 0.0, 0.3], np.float32), device=DEV)
    dk.draw_goal_mask(wp.array(np.ones(n, np.int32), dtype=wp.int32, device=DEV), counter, prob, mask, seed=3)
    m = mask.numpy().copy()  # on the CPU numpy() shares the array's memory
    assert m[:, 0].all() and not m[:, 1].any() and abs(m[:, 2].mean() - 0.3) < 0.05
    assert counter.numpy()[0] == 1
    # only the flagged worlds re-draw; the counter moves, so their draws are new ones
    reset = np.zeros(n, np.int32)
    reset[:1000] = 1
    dk.draw_goal_mask(wp.array(reset, dtype=wp.int32, device=DEV), counter, prob, mask, seed=3)
    m2 = mask.numpy()
    np.testing.assert_array_equal(m2[1000:], m[1000:])
    assert (m2[:1000, 2] != m[:1000, 2]).any()
