"""The built-in hands' wrist rest frame: zero hinge angles = palm down, fingers along world +x,
and the 3-hinge wrist (rest * Rx Ry Rz) stays far from its singularity (middle hinge
ry = +-pi/2) on every frame of the bundled corpus."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dexplore.assets import load_hand, mano_wrist_frame
from dexplore.data import load_corpus
from dexplore.data.rotations import quat_mul

HANDS = ["inspire", "allegro"]
MIN_MARGIN = 0.35  # rad: required distance of |ry| from pi/2 over the corpus


def _rest_rotation(spec) -> Rotation:
    """Rotation of the wrist joint's parent frame as Newton imports it (what the sim uses)."""
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from dexplore.sim.builder import build_hand_builder
    from dexplore.sim.config import SimConfig

    hb = build_hand_builder(spec, SimConfig(world_count=1, device="cpu"))
    x_p = np.asarray(hb.joint_X_p[0], float)
    assert np.allclose(x_p[:3], 0.0)
    return Rotation.from_quat(x_p[3:])


def _hinges(rest: Rotation, world: Rotation) -> np.ndarray:
    # oracle: rest * Rx(rx) Ry(ry) Rz(rz) is scipy's intrinsic "XYZ" sequence
    return (rest.inv() * world).as_euler("XYZ")


@pytest.fixture(scope="module")
def corpus_keypoints() -> np.ndarray:
    """(F, 21, 3) MANO keypoints of every frame of every bundled sequence."""
    return np.concatenate([r.keypoints for r in load_corpus()])


@pytest.mark.parametrize("name", HANDS)
def test_rest_frame_is_palm_down_fingers_forward(name):
    spec = load_hand(name)
    m = mujoco.MjModel.from_xml_path(str(spec.model_path))
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)  # qpos = 0: every wrist coordinate at zero
    rot = d.xmat[m.body(spec.root_body).id].reshape(3, 3)
    # palm frame: +x palmar normal, +y index side, +z fingers (build_models.py)
    assert np.allclose(rot[:, 0], [0, 0, -1], atol=1e-6)  # palm faces down
    assert np.allclose(rot[:, 2], [1, 0, 0], atol=1e-6)  # fingers along world +x
    assert np.allclose(rot[:, 1], [0, 1, 0], atol=1e-6)
    # Newton reads the same rest frame as the wrist joint's parent frame
    assert np.allclose(_rest_rotation(spec).as_matrix(), rot, atol=1e-6)


def test_yaw_and_roll_are_not_the_middle_hinge():
    """Hand computation: a world-z rotation is a rotation about the rest frame's -x
    (rest maps x to -z), so Rz_world(yaw) * rest * Rz_palm(roll) = rest * Rx(-yaw) * Rz(roll):
    hinges (-yaw, 0, roll), the middle one untouched."""
    rest = _rest_rotation(load_hand("inspire"))
    for yaw, roll in [(0.0, 0.0), (1.2, 0.0), (0.0, np.pi / 2), (-2.5, 1.1), (0.7, -3.0)]:
        world = Rotation.from_euler("z", yaw) * rest * Rotation.from_euler("z", roll)
        assert np.allclose(_hinges(rest, world), [-yaw, 0.0, roll], atol=1e-6)
    # the middle hinge pitches the fingers out of the horizontal plane: fingers down by 0.4 rad
    world = Rotation.from_euler("y", 0.4) * rest
    assert np.allclose(_hinges(rest, world), [0.0, 0.4, 0.0], atol=1e-6)


@pytest.mark.parametrize("name", HANDS)
def test_corpus_root_poses_far_from_wrist_singularity(name, corpus_keypoints):
    """The robot root orientation of every corpus frame (as the env's reference bank builds it:
    MANO wrist frame * mano_wrist_to_root) keeps the middle hinge away from +-pi/2."""
    spec = load_hand(name)
    rest = _rest_rotation(spec)
    _, wquat = mano_wrist_frame(corpus_keypoints)
    align = np.asarray(spec.mano_wrist_to_root, float)
    root = Rotation.from_quat(quat_mul(wquat, np.broadcast_to(align[3:], wquat.shape)))
    ry = _hinges(rest, root)[:, 1]
    margin = np.pi / 2 - np.abs(ry)
    assert len(ry) > 1000
    assert margin.min() > MIN_MARGIN, f"{name}: a frame is {margin.min():.3f} rad from the wrist singularity"
