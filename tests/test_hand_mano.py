"""MANO wrist frame, Kabsch, and the stored palm alignment of the built-in hands."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dexplore.assets.hand_fit import fit_palm_alignment
from dexplore.assets.hand_mano import kabsch, mano_template_keypoints, mano_wrist_frame
from dexplore.assets.hands import load_hand


def _toy_hand() -> np.ndarray:
    """Wrist at 0, middle1 on +x, index1 at +y, ring1 at -y (plus off-plane clutter in the
    points the frame does not read): the frame is the identity by construction."""
    kp = np.random.default_rng(0).normal(size=(21, 3))
    kp[0] = (0, 0, 0)
    kp[9] = (0.09, 0, 0)
    kp[5] = (0.08, 0.02, 0.004)   # off-axis x and z parts are removed by the construction
    kp[13] = (0.085, -0.02, 0.004)
    return kp


def test_wrist_frame_identity_by_construction():
    pos, quat = mano_wrist_frame(_toy_hand())
    assert np.allclose(pos, 0) and quat.shape == (4,)
    # y = (index1 - ring1) minus its x part = (0, 0.04, 0) exactly -> identity
    assert np.allclose(np.abs(quat), [0, 0, 0, 1], atol=1e-12)


def test_wrist_frame_equivariant_and_batched():
    kp = _toy_hand()
    rots = Rotation.random(6, random_state=1)
    t = np.random.default_rng(2).normal(size=(6, 3))
    moved = np.einsum("nij,kj->nki", rots.as_matrix(), kp) + t[:, None, :]
    pos, quat = mano_wrist_frame(moved.reshape(2, 3, 21, 3))
    assert pos.shape == (2, 3, 3) and quat.shape == (2, 3, 4)
    assert np.allclose(pos.reshape(6, 3), t)
    # frame of a rigidly moved hand = the motion composed with the identity frame
    err = (Rotation.from_quat(quat.reshape(6, 4)) * rots.inv()).magnitude()
    assert np.all(err < 1e-9)


def test_template_frame_is_right_handed():
    kp = mano_template_keypoints()
    r = Rotation.from_quat(mano_wrist_frame(kp)[1]).as_matrix()
    assert np.allclose(r.T @ r, np.eye(3)) and np.linalg.det(r) == pytest.approx(1.0)
    # in the flat template every fingertip lies well ahead of the wrist along x
    local = (kp - kp[0]) @ r
    assert np.all(local[[8, 12, 16, 20], 0] > 0.1)
    assert local[8, 1] > 0 > local[20, 1]  # index on +y, pinky on -y


def test_kabsch_recovers_known_transform():
    pts = np.random.default_rng(3).normal(size=(7, 3))
    r = Rotation.from_rotvec([0.3, -0.8, 1.1]).as_matrix()
    t = np.array([0.1, -0.2, 0.05])
    r_est, t_est = kabsch(pts, pts @ r.T + t)
    assert np.allclose(r_est, r, atol=1e-10) and np.allclose(t_est, t, atol=1e-10)


@pytest.mark.parametrize("name", ["inspire", "allegro"])
def test_stored_palm_alignment_reproduces(name):
    spec = load_hand(name)
    pose, rms = fit_palm_alignment(spec)
    stored = np.array(spec.mano_wrist_to_root)
    assert np.allclose(stored[:3], pose[:3], atol=2e-6)
    assert (Rotation.from_quat(stored[3:]) * Rotation.from_quat(pose[3:]).inv()).magnitude() < 1e-5
    # robot fingers (+z of the root) point along the MANO wrist x (toward middle1)
    assert Rotation.from_quat(stored[3:]).apply([0, 0, 1])[0] > 0.95
    assert rms < 0.07
