"""Hands: built-in specs, spec-file validation, BYO hands, FK against the official URDFs."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dexplore.assets.hands import hand_names, hand_summary, load_hand

INSPIRE_URDF = "inspire_hand/dex-urdf/robots/hands/inspire_hand/inspire_hand_right.urdf"
ALLEGRO_URDF = "allegro_hand/dex-urdf/robots/hands/allegro_hand/allegro_hand_right.urdf"
# our keypoint name -> the official URDF link at the same point
OFFICIAL_LINK = {
    "inspire": {"wrist": "base", "thumb_tip": "thumb_tip", "index_tip": "index_tip", "middle_tip": "middle_tip",
                "ring_tip": "ring_tip", "pinky_tip": "pinky_tip"},
    "allegro": {"wrist": "wrist", "thumb_tip": "link_15.0_tip", "index_tip": "link_3.0_tip",
                "middle_tip": "link_7.0_tip", "ring_tip": "link_11.0_tip", "thumb_medial": "link_14.0",
                "index_medial": "link_2.0", "middle_medial": "link_6.0", "ring_medial": "link_10.0"},
}
ROOT_LINK = {"inspire": "base", "allegro": "base_link"}


# ------------------------------------------------------------------ NumPy URDF FK oracle
def _rpy(r, p, y):
    return Rotation.from_euler("xyz", [r, p, y]).as_matrix()  # extrinsic x-y-z = URDF rpy


def urdf_fk(path: Path, root: str, q: dict[str, float]) -> dict[str, np.ndarray]:
    """Link-origin positions in the ``root`` link frame, {link: (3,)} [m].
    Revolute joints rotate about their axis by q[name] (0 when absent)."""
    joints = ET.parse(path).getroot().findall("joint")
    children: dict[str, list] = {}
    for j in joints:
        children.setdefault(j.find("parent").get("link"), []).append(j)
    out = {root: np.zeros(3)}
    stack = [(root, np.eye(3), np.zeros(3))]
    while stack:
        link, rot, pos = stack.pop()
        for j in children.get(link, []):
            o = j.find("origin")
            xyz = np.array([float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()])
            rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
            r_j = rot @ _rpy(*rpy)
            p_j = pos + rot @ xyz
            if j.get("type") in ("revolute", "continuous"):
                axis = np.array([float(v) for v in j.find("axis").get("xyz").split()])
                r_j = r_j @ Rotation.from_rotvec(axis / np.linalg.norm(axis) * q.get(j.get("name"), 0.0)).as_matrix()
            child = j.find("child").get("link")
            out[child] = p_j
            stack.append((child, r_j, p_j))
    return out


def mjcf_keypoints(spec, q: dict[str, float], frame: str = "root") -> dict[str, np.ndarray]:
    """Our model's keypoints at wrist joints 0, in its root (palm) body frame or in the world
    (``frame="world"``; the palm body has a fixed rest orientation in the MJCF)."""
    m = mujoco.MjModel.from_xml_path(str(spec.model_path))
    d = mujoco.MjData(m)
    for name, v in q.items():
        d.qpos[m.jnt_qposadr[m.joint(name).id]] = v
    mujoco.mj_kinematics(m, d)
    root = m.body(spec.root_body).id
    r_root, p_root = (np.eye(3), np.zeros(3)) if frame == "world" else (d.xmat[root].reshape(3, 3), d.xpos[root])
    return {k.name: r_root.T @ (d.xpos[m.body(k.body).id] + d.xmat[m.body(k.body).id].reshape(3, 3) @ np.array(k.offset)
                                - p_root) for k in spec.keypoints}


def random_pose(spec, rng) -> dict[str, float]:
    """Actuated joints uniform in range; mimic joints by their rule (both models)."""
    m = mujoco.MjModel.from_xml_path(str(spec.model_path))
    q = {j: rng.uniform(*m.jnt_range[m.joint(j).id]) for j in spec.actuated_joints}
    for mj in spec.mimic_joints:
        q[mj.joint] = mj.multiplier * q[mj.driver] + mj.offset
    return q


# ------------------------------------------------------------------ built-in hands
@pytest.mark.parametrize("name", ["inspire", "allegro"])
def test_builtin_hand_loads_and_validates(name):
    assert name in hand_names()
    spec = load_hand(name)
    spec.validate()
    assert spec.name == name and spec.model_format == "mjcf" and spec.side == "right"
    assert spec.model_path.is_absolute() and spec.model_path.is_file()
    assert spec.wrist_joints == ("wrist_x", "wrist_y", "wrist_z", "wrist_rx", "wrist_ry", "wrist_rz")
    assert spec.keypoints[0].mano_index == 0 and set(spec.fingertips) <= set(spec.keypoints)
    assert spec.finger_gains == (100.0, 10.0)


def test_dof_counts():
    ins, al = load_hand("inspire"), load_hand("allegro")
    assert (ins.num_finger_dofs, ins.num_actuated, ins.num_mimic, ins.num_actions, ins.num_dofs) == (12, 6, 6, 12, 18)
    assert (al.num_finger_dofs, al.num_actuated, al.num_mimic, al.num_actions, al.num_dofs) == (16, 16, 0, 22, 22)
    assert [k.mano_index for k in ins.fingertips] == [4, 8, 12, 16, 20]
    assert sorted(k.mano_index for k in al.keypoints) == [0, 2, 4, 6, 8, 10, 12, 14, 16]
    m = mujoco.MjModel.from_xml_path(str(ins.model_path))
    assert tuple(m.joint(i).name for i in range(6, m.njnt)) == ins.finger_joints


@pytest.mark.parametrize("name", ["inspire", "allegro"])
def test_mjcf_actuators_gravcomp_no_equality(name):
    spec = load_hand(name)
    m = mujoco.MjModel.from_xml_path(str(spec.model_path))
    assert m.neq == 0  # mimic joints are PD-driven by the sim, not constrained
    assert m.nu == 6 + spec.num_finger_dofs
    kp_l, kd_l, kp_a, kd_a = spec.wrist_gains
    kp, kd = spec.finger_gains
    by_joint = {m.joint(m.actuator_trnid[a, 0]).name: a for a in range(m.nu)}
    for j in spec.wrist_joints[:3]:
        assert m.actuator_gainprm[by_joint[j], 0] == kp_l and m.actuator_biasprm[by_joint[j], 2] == -kd_l
    for j in spec.wrist_joints[3:]:
        assert m.actuator_gainprm[by_joint[j], 0] == kp_a and m.actuator_biasprm[by_joint[j], 2] == -kd_a
    for j in spec.finger_joints:
        assert m.actuator_gainprm[by_joint[j], 0] == kp and m.actuator_biasprm[by_joint[j], 2] == -kd
    assert np.all(m.body_gravcomp[1:] == 1.0)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert d.ncon == 0  # no self-contact at the zero pose (palm-housing pairs excluded)


def test_summary_masses():
    # URDF masses (FACTS 1.5, 2.2): Inspire total 0.1918 kg; Allegro simlab v4 total 0.9549 kg
    # (fixed tip links merged into the distal links).
    s_ins, s_al = hand_summary(load_hand("inspire")), hand_summary(load_hand("allegro"))
    assert s_ins["mass_kg"] == pytest.approx(0.19179, abs=1e-4)
    assert s_al["mass_kg"] == pytest.approx(0.9549, abs=1e-4)
    assert (s_ins["dofs"], s_ins["actuated"], s_ins["mimic"], s_ins["contact_bodies"]) == (18, 6, 6, 13)
    assert (s_al["dofs"], s_al["actuated"], s_al["mimic"], s_al["keypoints"]) == (22, 16, 0, 9)


@pytest.mark.parametrize("name", ["inspire", "allegro"])
def test_pd_gains_stable_and_tracking(name):
    """Paper gains 100 / 10 with the sim's substep dt 1/480: a step to 60% of each
    finger range settles (kd/kp = 0.1 s time constant) without blowing up."""
    spec = load_hand(name)
    m = mujoco.MjModel.from_xml_path(str(spec.model_path))
    m.opt.timestep, m.opt.integrator = 1.0 / 480.0, mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    d = mujoco.MjData(m)
    lo, hi = m.actuator_ctrlrange[6:, 0], m.actuator_ctrlrange[6:, 1]
    d.ctrl[:6] = [0.05, -0.03, 0.1, 0.3, -0.2, 0.4]
    d.ctrl[6:] = lo + 0.6 * (hi - lo)
    for _ in range(480):
        mujoco.mj_step(m, d)
    assert np.all(np.isfinite(d.qpos))
    assert np.abs(d.qpos[:6] - d.ctrl[:6]).max() < 1e-3
    assert np.abs(d.qpos[6:] - d.ctrl[6:]).max() < 0.03


@pytest.mark.parametrize("name", ["inspire", "allegro"])
def test_newton_imports_model(name):
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    import newton

    spec = load_hand(name)
    b = newton.ModelBuilder()
    b.add_mjcf(str(spec.model_path))
    assert b.joint_dof_count == spec.num_dofs
    ke = np.array(b.joint_target_ke)
    assert np.allclose(ke[:6], [spec.wrist_gains[0]] * 3 + [spec.wrist_gains[2]] * 3)
    assert np.allclose(ke[6:], spec.finger_gains[0])
    model = b.finalize("cpu")
    state = model.state()
    rng = np.random.default_rng(0)
    q = random_pose(spec, rng)
    jq = model.joint_q.numpy().copy()
    labels = [lbl.split("/")[-1] for lbl in model.joint_label]
    for j, v in q.items():
        jq[model.joint_q_start.numpy()[labels.index(j)]] = v
    model.joint_q.assign(jq)
    newton.eval_fk(model, model.joint_q, model.joint_qd, state)
    body_q = state.body_q.numpy()
    bodies = [lbl.split("/")[-1] for lbl in model.body_label]
    ref = mjcf_keypoints(spec, q, frame="world")
    for k in spec.fingertips:
        x = body_q[bodies.index(k.body)]
        p = x[:3] + Rotation.from_quat(x[3:]).apply(k.offset)
        assert np.linalg.norm(p - ref[k.name]) < 1e-5


# ------------------------------------------------------------------ FK vs official URDFs
@pytest.mark.parametrize("name,urdf", [("inspire", INSPIRE_URDF), ("allegro", ALLEGRO_URDF)])
def test_fk_matches_official_urdf(name, urdf, reference_assets):
    spec = load_hand(name)
    rng = np.random.default_rng(1)
    poses = [{j: 0.0 for j in spec.finger_joints}] + [random_pose(spec, rng) for _ in range(20)]
    worst = 0.0
    for q in poses:
        ours = mjcf_keypoints(spec, q)
        official = urdf_fk(reference_assets / urdf, ROOT_LINK[name], q)
        for kp_name, link in OFFICIAL_LINK[name].items():
            worst = max(worst, float(np.linalg.norm(ours[kp_name] - official[link])))
    assert worst < 5e-3, f"{name}: worst keypoint mismatch {worst * 1000:.2f} mm"


def test_fk_oracle_hand_computed(tmp_path):
    """The oracle itself on a 1-joint URDF shaped like the Allegro index root: joint at
    (0, 0.0435, -0.001542) rolled -5 deg about x, tip 0.1475 m along the link z
    (= 0.0164 + 0.054 + 0.0384 + 0.0387) -> y = 0.0435 + 0.1475 sin 5deg,
    z = -0.001542 + 0.1475 cos 5deg; a +90 deg hinge about y swings the tip onto +x."""
    p = tmp_path / "t.urdf"
    p.write_text("""<robot name="t"><link name="b"/><link name="a"/><link name="c"/>
      <joint name="j0" type="revolute"><parent link="b"/><child link="a"/>
        <origin xyz="0 0.0435 -0.001542" rpy="-0.0872664626 0 0"/><axis xyz="0 1 0"/></joint>
      <joint name="tip" type="fixed"><parent link="a"/><child link="c"/><origin xyz="0 0 0.1475"/></joint></robot>""")
    a = 0.0872664626
    assert np.allclose(urdf_fk(p, "b", {})["c"], [0, 0.0435 + 0.1475 * np.sin(a), -0.001542 + 0.1475 * np.cos(a)], atol=1e-9)
    assert urdf_fk(p, "b", {"j0": np.pi / 2})["c"][0] == pytest.approx(0.1475, abs=1e-9)


def test_finger_effort_limits_reach_the_model():
    """The spec's finger torque limit becomes every finger DOF's effort limit (MuJoCo clamps
    the P+D actuator force to it); the wrist stays unlimited."""
    import newton

    from dexplore.sim.builder import build_hand_builder
    from dexplore.sim.config import SimConfig

    for name, limit in (("inspire", 1.0), ("allegro", 0.7)):
        spec = load_hand(name)
        assert spec.finger_effort_limit == limit
        hb = build_hand_builder(spec, SimConfig(world_count=1))
        eff = np.asarray(hb.joint_effort_limit, float)
        assert np.allclose(eff[6:], limit)
        assert (eff[:6] > 100 * limit).all()
        assert isinstance(hb, newton.ModelBuilder)


def test_bad_finger_effort_limit(tmp_path):
    import shutil

    from dexplore.assets import HandSpecError
    from dexplore.assets.hands import spec_file_of

    src = spec_file_of("inspire")
    for f in src.parent.iterdir():
        shutil.copy(f, tmp_path / f.name)
    spec = tmp_path / src.name
    spec.write_text(spec.read_text().replace("finger_effort_limit = 1.0", "finger_effort_limit = -2"))
    with pytest.raises(HandSpecError, match="finger_effort_limit") as e:
        load_hand(spec)
    assert str(spec) in str(e.value)
