"""The URDF view of the bundled hands: pinocchio's forward kinematics of the view equal MuJoCo's of
the model it was written from, the mimic joints carry the spec's coefficients, and a hand the view
cannot express is refused naming its spec."""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from dexplore.assets import HandSpecError, load_hand
from dexplore.assets.hand_urdf import keypoint_link, urdf_view, write_urdf_view

pin = pytest.importorskip("pinocchio")


@pytest.mark.parametrize("hand", ["inspire", "allegro"])
def test_view_forward_kinematics_match_mujoco(hand, tmp_path):
    import mujoco

    spec = load_hand(hand)
    model = pin.buildModelFromUrdf(str(write_urdf_view(spec, tmp_path / "h.urdf")))
    data = model.createData()
    assert sorted(model.names[1:]) == sorted(spec.finger_joints)  # no wrist joints: the palm is the root
    mj = mujoco.MjModel.from_xml_path(str(spec.model_path))
    d = mujoco.MjData(mj)
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = np.zeros(model.nq)
        for i in range(1, model.njoints):
            j = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, model.names[i])
            q[model.idx_qs[i]] = d.qpos[mj.jnt_qposadr[j]] = rng.uniform(*mj.jnt_range[j])
        mujoco.mj_forward(mj, d)
        pin.framesForwardKinematics(model, data, q)
        root = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, spec.root_body)
        r0, p0 = d.xmat[root].reshape(3, 3), d.xpos[root]
        for k in spec.keypoints:
            b = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, k.body)
            world = d.xpos[b] + d.xmat[b].reshape(3, 3) @ np.asarray(k.offset)
            got = data.oMf[model.getFrameId(keypoint_link(spec, k.name))].translation
            np.testing.assert_allclose(got, r0.T @ (world - p0), atol=1e-8)


def test_inspire_view_has_the_specs_mimic_joints():
    spec = load_hand("inspire")
    robot = ET.fromstring(urdf_view(spec))
    mimic = {j.get("name"): j.find("mimic") for j in robot.findall("joint") if j.find("mimic") is not None}
    assert set(mimic) == {m.joint for m in spec.mimic_joints} and len(mimic) == 6
    for m in spec.mimic_joints:
        el = mimic[m.joint]
        assert el.get("joint") == m.driver
        assert float(el.get("multiplier")) == m.multiplier and float(el.get("offset")) == m.offset


def test_usd_hand_refused_naming_spec():
    spec = dataclasses.replace(load_hand("inspire"), model_format="usd")
    with pytest.raises(HandSpecError, match=r"spec\.toml: .*usd model; a URDF view"):
        urdf_view(spec)
