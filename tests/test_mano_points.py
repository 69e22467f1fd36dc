"""MANO vertices / joints without MANO files -> 21 keypoints and a reference, checked against
MANO forward kinematics (the loaders' stand-in MANO model through smplx) on the same pose."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dexplore.data import ReferenceError
from dexplore.data.loaders import keypoints_from_mano_points, mano_forward, reference_from_mano_points
from dexplore.data.loaders.mano import MANO_TO_21
from test_loaders import fake_mano

T = 5


@pytest.fixture(scope="module")
def mano_run(tmp_path_factory):
    """(vertices (T, 778, 3), joints (T, 16, 3), keypoints (T, 21, 3) from mano_forward) [m]."""
    smplx = pytest.importorskip("smplx")
    import torch

    folder = tmp_path_factory.mktemp("mano")
    fake_mano(folder)
    rng = np.random.default_rng(3)
    orient, transl = rng.normal(scale=0.5, size=(T, 3)), rng.normal(scale=0.2, size=(T, 3))
    kp, _ = mano_forward(folder / "MANO_RIGHT.pkl", "right", orient, np.zeros((T, 45)), transl)
    model = smplx.MANO(str(folder / "MANO_RIGHT.pkl"), is_rhand=True, use_pca=False, flat_hand_mean=True, batch_size=T)
    with torch.no_grad():
        out = model(global_orient=torch.tensor(orient, dtype=torch.float32), hand_pose=torch.zeros(T, 45),
                    transl=torch.tensor(transl, dtype=torch.float32))
    return out.vertices.double().numpy(), out.joints[:, :16].double().numpy(), kp


def test_joints_and_vertices_give_the_fk_keypoints(mano_run):
    v, j, kp = mano_run
    np.testing.assert_allclose(keypoints_from_mano_points(vertices=v, joints=j), kp, atol=1e-6)
    np.testing.assert_allclose(keypoints_from_mano_points(vertices=v * 1000, joints=j * 1000), kp, atol=1e-6)  # mm
    np.testing.assert_allclose(keypoints_from_mano_points(joints=kp), kp)  # 21 in keypoint order
    mano_order = np.zeros_like(kp)
    mano_order[:, list(MANO_TO_21)] = kp  # 16 MANO joints then the 5 tips
    np.testing.assert_allclose(keypoints_from_mano_points(joints=mano_order, joint_order="mano"), kp)


def test_vertices_with_a_regressor(mano_run):
    v, j, kp = mano_run
    reg = np.zeros((16, 778))
    reg[np.arange(16), np.arange(16)] = 1.0  # the stand-in model's regressor: joint j on vertex j
    np.testing.assert_allclose(keypoints_from_mano_points(vertices=v, joint_regressor=reg), kp, atol=1e-6)


def test_reference_from_points_is_valid_and_says_what_it_lacks(mano_run):
    v, j, kp = mano_run
    quat = Rotation.random(T, random_state=1).as_quat()
    ref = reference_from_mano_points("seq", np.zeros((T, 3)), quat, "box", 30.0, vertices=v, joints=j)
    assert ref.num_frames == T and ref.meta["joint_rotations"] == "absent"
    np.testing.assert_allclose(ref.keypoints, kp, atol=1e-6)
    assert np.allclose(ref.joint_rotations, [0, 0, 0, 1])


@pytest.mark.parametrize("kwargs,problem", [
    (dict(vertices=np.zeros((T, 778, 3))), r"the 16 MANO joints cannot be had from the vertices alone .* pass joints="),
    (dict(joints=np.zeros((T, 16, 3))), r"16 MANO joints need the vertices too"),
    (dict(vertices=np.zeros((T, 700, 3)), joints=np.zeros((T, 16, 3))), r"vertices must have shape \(T, 778, 3\)"),
    (dict(joints=np.ones((T, 21, 3))), r"wrist to middle MCP is 0 \(file units\)"),
    (dict(joints=np.zeros((T, 20, 3))), r"joints must hold 16 \(MANO\) or 21 points per frame, got 20"),
])
def test_bad_points_are_one_line(kwargs, problem):
    with pytest.raises(ReferenceError, match=r"^grab-like\.npz: " + problem):
        keypoints_from_mano_points(where="grab-like.npz", **kwargs)
