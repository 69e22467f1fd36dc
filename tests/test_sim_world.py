"""HandObjectWorld on CPU: PD holding, mimic coupling, drop and rest, masked reset,
divergence, contacts, randomized mass. One 3-world Inspire scene is built per module."""

import numpy as np
import pytest
import trimesh
import warp as wp

from dexplore.assets.hands import load_hand
from dexplore.assets.objects import load_object
from dexplore.sim.config import SimConfig
from dexplore.sim.world import HandObjectWorld

N = 3
# palm frame: fingers along +z, they curl towards +x (palm normal). Ry(+90 deg) turns the
# palm to face down with the fingers along world +x.
PALM_DOWN = np.array([0.0, np.sqrt(0.5), 0.0, np.sqrt(0.5)])


@pytest.fixture(scope="module")
def world():
    hand = load_hand("inspire")
    objects = [load_object("box"), load_object("sphere")]
    cfg = SimConfig(world_count=N, substeps=4, seed=3, shape_scale=(0.8**3, 1.0))  # randomized scales
    return HandObjectWorld.build(hand, objects, np.array([0, 1, 1]), cfg)


def _home(world):
    """Reset every world: hand in the air with open fingers, object resting at the origin."""
    n, J = world.cfg.world_count, world.finger_count
    # palm down, fingers along +x: the wrist rest pose (far from the hinge singularity)
    wrist = np.tile([0.0, 0.0, 0.3, 0, np.sqrt(0.5), 0, np.sqrt(0.5)], (n, 1))
    fq = np.tile(np.clip(0.0, world.layout.finger_lower, world.layout.finger_upper), (n, 1))
    rest = np.array([world.objects[i].rest_height for i in world.object_index]) * world.randomization.shape_scale
    obj = np.zeros((n, 7)); obj[:, 2] = rest; obj[:, 6] = 1.0
    world.reset(np.ones(n, bool), wrist, fq, obj)
    return wrist, fq, obj


def test_layout_and_views(world):
    L = world.layout
    assert world.actions.shape == (N, 6 + 6) and world.joint_q.shape == (N, 12)
    assert world.keypoints.shape == (N, 6) and world.body_pose.shape == (N, 13, 7)
    assert world.contacts.shape == (N, 13) and world.diverged.shape == (N,)
    views = world.torch_views()
    assert views["joint_q"].data_ptr() == world.joint_q.ptr
    assert tuple(views["keypoints"].shape) == (N, 6, 3) and tuple(views["targets"].shape) == (N, 18)
    assert L.coords_per_world == 6 + 12 + 7


def test_pd_holds_targets_and_mimic_follows(world):
    _home(world)
    L = world.layout
    a = world.actions.numpy().copy()
    a[:, :6] = 0.0
    a[:, 6:] = [-0.5, 0.2, 0.3, -0.2, 0.0, 0.5]
    world.actions.assign(a)
    # 2 s: the finger torque limit (1 N m) saturates the PD on large steps, so the thumb
    # overshoots by ~0.2 rad at 0.8 s and settles by ~1.5 s
    for _ in range(60):
        world.step()
    tq = world.control.joint_target_q.numpy().reshape(N, -1)[:, L.finger_q]
    # oracle: channel -> lo + (a + 1) / 2 * (hi - lo); mimic = mult * driver + offset, clamped
    lo, hi = L.finger_lower, L.finger_upper
    names = world.finger_names
    spec = world.hand
    expect = np.zeros((N, 12))
    for ch, jn in enumerate(spec.actuated_joints):
        s = names.index(jn)
        expect[:, s] = lo[s] + (a[:, 6 + ch] + 1) / 2 * (hi[s] - lo[s])
    for m in spec.mimic_joints:
        s, d = names.index(m.joint), names.index(m.driver)
        expect[:, s] = np.clip(m.multiplier * expect[:, d] + m.offset, lo[s], hi[s])
    assert np.allclose(tq, expect, atol=1e-5)
    # the hand is in free air: torque-limited PD (100 / 10, 1 N m) reaches the targets within 0.02 rad
    assert np.abs(world.joint_q.numpy() - expect).max() < 0.02
    # zero wrist residual: the wrist stays where it was (gravity compensated)
    assert np.allclose(world.wrist_pose.numpy()[:, :3], [0, 0, 0.3], atol=5e-3)


def test_wrist_residual_moves_wrist_world_frame(world):
    world.set_wrist_frame("world")
    try:
        _home(world)
        a = world.actions.numpy().copy()
        a[:, :6] = 0.0
        a[0, 2] = 1.0  # +2 cm per step in z
        a[1, 5] = 1.0  # +0.1 rad per step about world z
        world.actions.assign(a)
        for _ in range(5):
            world.step()
        wp_ = world.wrist_pose.numpy()
        assert 0.3 + 0.05 < wp_[0, 2] < 0.3 + 0.11  # at most 5 x 2 cm
        yaw = 2 * np.arctan2(wp_[1, 5], wp_[1, 6])
        assert 0.25 < yaw < 0.55
        assert np.allclose(wp_[2, :3], [0, 0, 0.3], atol=5e-3)
    finally:
        world.set_wrist_frame("root")


def test_wrist_residual_moves_wrist_root_frame(world):
    """Default: residuals along and about the wrist's own axes. Palm down is a +90 deg turn
    about world y, so the wrist's z axis points along world +x."""
    from scipy.spatial.transform import Rotation

    assert world.cfg.wrist_frame == "root"
    wrist, _, _ = _home(world)
    a = world.actions.numpy().copy()
    a[:, :6] = 0.0
    a[0, 2] = 1.0  # +2 cm per step along the wrist's z = world +x
    a[1, 5] = 1.0  # +0.1 rad per step about the wrist's z
    world.actions.assign(a)
    for _ in range(5):
        world.step()
    wp_ = world.wrist_pose.numpy()
    assert 0.05 < wp_[0, 0] < 0.11 and abs(wp_[0, 1]) < 5e-3 and abs(wp_[0, 2] - 0.3) < 5e-3
    rel = Rotation.from_quat(wrist[1, 3:]).inv() * Rotation.from_quat(wp_[1, 3:])  # in the wrist frame
    rv = rel.as_rotvec()
    assert 0.25 < rv[2] < 0.55 and np.abs(rv[:2]).max() < 0.02
    assert np.allclose(wp_[1, :3], [0, 0, 0.3], atol=5e-3)
    assert np.allclose(wp_[2, :3], [0, 0, 0.3], atol=5e-3)


def test_drop_lands_and_rests(world):
    _, fq, obj = _home(world)
    drop = obj.copy()
    drop[0, 2] += 0.08
    world.reset(np.array([True, False, False]), np.tile([0.0, 0.0, 0.3, 0, 0, 0, 1], (N, 1)), fq, drop)
    for _ in range(30):  # 1 s
        world.step()
    z = world.object_pose.numpy()[0, 2]
    rest = obj[0, 2]  # box half height x scale
    assert abs(z - rest) < 2e-3
    assert np.abs(world.object_vel.numpy()[0]).max() < 0.05


def test_masked_reset_touches_only_masked_worlds(world):
    _home(world)
    a = world.actions.numpy(); a[:, 6:] = 0.5; world.actions.assign(a)
    for _ in range(3):
        world.step()
    q_before = world.state.joint_q.numpy().copy().reshape(N, -1)
    qd_before = world.state.joint_qd.numpy().copy().reshape(N, -1)
    tgt_before = world.control.joint_target_q.numpy().copy().reshape(N, -1)
    act_before = world.actions.numpy().copy()
    wrist = np.tile([0.05, -0.02, 0.25, 0, 0, 0, 1], (N, 1))
    wrist[1, 3:] = [0.1, 0.2, 0.3, 0.9]
    wrist[1, 3:] /= np.linalg.norm(wrist[1, 3:])
    fq = np.tile(np.linspace(0.1, 0.4, 12), (N, 1))
    obj = np.tile([0.1, 0.1, 0.2, 0, 0, 0, 1], (N, 1))
    world.reset(np.array([False, True, False]), wrist, fq, obj)
    q = world.state.joint_q.numpy().reshape(N, -1)
    for w in (0, 2):
        assert np.array_equal(q[w], q_before[w])
        assert np.array_equal(world.state.joint_qd.numpy().reshape(N, -1)[w], qd_before[w])
        assert np.array_equal(world.control.joint_target_q.numpy().reshape(N, -1)[w], tgt_before[w])
        assert np.array_equal(world.actions.numpy()[w], act_before[w])
    wpose = world.wrist_pose.numpy()[1]
    assert np.allclose(wpose[:3], wrist[1, :3], atol=1e-5)
    assert min(np.abs(wpose[3:] - wrist[1, 3:]).max(), np.abs(wpose[3:] + wrist[1, 3:]).max()) < 1e-5
    assert np.allclose(world.joint_q.numpy()[1], fq[1], atol=1e-6)
    assert np.allclose(world.object_pose.numpy()[1], obj[1], atol=1e-6)
    assert np.allclose(world.actions.numpy()[1, :6], 0.0)


def test_nan_is_flagged_isolated_and_cleared(world):
    wrist, fq, obj = _home(world)
    world.step()
    q = world.state.joint_q.numpy()
    q = q.copy()
    nq = world.layout.coords_per_world
    q[1 * nq + 8] = np.nan
    world.state.joint_q.assign(q)
    world.step()
    assert world.diverged.numpy().tolist() == [0, 1, 0]
    for name in ("wrist_pose", "object_pose", "joint_q", "keypoints"):
        assert np.isfinite(getattr(world, name).numpy()).all(), name
    world.step()
    assert world.diverged.numpy().tolist() == [0, 1, 0]
    assert np.allclose(world.object_pose.numpy()[[0, 2], :3], obj[[0, 2], :3], atol=2e-3)
    world.reset(np.array([False, True, False]), wrist, fq, obj)
    assert world.diverged.numpy().tolist() == [0, 0, 0]
    for _ in range(3):
        world.step()
    assert world.diverged.numpy().tolist() == [0, 0, 0]
    assert np.allclose(world.object_pose.numpy()[1, :3], obj[1, :3], atol=2e-3)


def test_object_mass_follows_density_and_scale(world):
    L, cfg, rnd = world.layout, world.cfg, world.randomization
    mass = world.model.body_mass.numpy()[np.arange(N) * L.bodies_per_world + L.object_body]
    for w in range(N):
        o = world.objects[world.object_index[w]]
        vol = sum(trimesh.Trimesh(v, f).volume for v, f in o.hulls)  # oracle: sum of hull volumes
        expect = cfg.density * vol * rnd.shape_scale[w] ** 3 * rnd.density_scale[w]
        assert mass[w] == pytest.approx(expect, rel=1e-3)


def test_closing_fingers_touch_the_object(world):
    _home(world)
    n = N
    # sphere (r 3.5 cm) resting at the origin; palm 6 cm above its centre in the palm frame's
    # +x (palm normal), 12 cm along the fingers: open fingers clear it, closing ones hit it.
    r = world.objects[1].rest_height * world.randomization.shape_scale[1]
    centre_palm = np.array([0.061, 0.0, 0.12])
    centre_world = np.array([0.0, 0.0, r])
    # Ry(90 deg): palm (x, y, z) -> world (z, y, -x)
    wrist_pos = centre_world - np.array([centre_palm[2], centre_palm[1], -centre_palm[0]])
    wrist = np.tile([*wrist_pos, *PALM_DOWN], (n, 1))
    fq = np.tile(np.clip(0.0, world.layout.finger_lower, world.layout.finger_upper), (n, 1))
    obj = np.tile([0, 0, r, 0, 0, 0, 1.0], (n, 1))
    mask = np.array([False, True, False])
    world.reset(mask, wrist, fq, obj)
    world.step()
    assert world.contacts.numpy()[1].sum() == 0  # open hand clears the sphere
    a = world.actions.numpy().copy()
    a[1, :6] = 0.0
    a[1, 6:] = [-1, -1, 1, 1, 1, 1]  # thumb stays open, four fingers close
    world.actions.assign(a)
    seen = np.zeros(world.contacts.shape[1], bool)
    for _ in range(20):
        world.step()
        seen |= world.contacts.numpy()[1].astype(bool)
    names = world.contact_body_names
    touched = {names[i] for i in np.flatnonzero(seen)}
    assert touched & {"index_intermediate", "middle_intermediate", "index_proximal", "middle_proximal"}
    assert not touched & {"thumb_proximal_base", "thumb_proximal", "thumb_intermediate", "thumb_distal"}
    assert world.contacts.numpy()[[0, 2]].sum() == 0


def test_reset_and_hold_palm_down_and_sideways(world):
    """Reset reproduces world palm poses near the common grasp orientations (palm down, palm
    sideways = a roll about the finger axis, a tilted and yawed palm), their hinge angles sit
    far from the wrist singularity (middle hinge ry = +-pi/2), and zero-residual actions hold them."""
    from scipy.spatial.transform import Rotation

    L = world.layout
    n = world.cfg.world_count
    down = Rotation.from_quat(PALM_DOWN)
    # the built-in hand rests palm down (wrist joint parent frame), and the default wrist
    # slides (which move along that frame's axes) put the palm at the world point (0, 0, 0.3)
    assert np.allclose(Rotation.from_quat(L.wrist_X_p[3:]).as_matrix(), down.as_matrix(), atol=1e-6)
    q0 = world.model.joint_q.numpy().reshape(n, -1)[:, L.wrist_q:L.wrist_q + 6]
    assert np.allclose(down.apply(q0[:, :3]), [0.0, 0.0, 0.3], atol=1e-6) and np.allclose(q0[:, 3:], 0.0)
    rots = [down,
            down * Rotation.from_euler("z", np.pi / 2),  # roll about the fingers (palm z): palm sideways
            Rotation.from_euler("z", 2.1) * Rotation.from_euler("y", 0.5) * down]  # fingers 0.5 rad down, yawed
    wrist = np.array([[0.02, -0.03, 0.25, *r.as_quat()] for r in rots])
    wrist[1, :3] = [-0.05, 0.04, 0.3]
    fq = np.tile(np.clip(0.0, L.finger_lower, L.finger_upper), (n, 1))
    obj = np.zeros((n, 7)); obj[:, 6] = 1.0
    obj[:, 2] = np.array([world.objects[i].rest_height for i in world.object_index]) * world.randomization.shape_scale
    world.reset(np.ones(n, bool), wrist, fq, obj)

    def rot_err(pose):
        return (Rotation.from_quat(pose[:, 3:]) * Rotation.from_quat(wrist[:, 3:]).inv()).magnitude()

    got = world.wrist_pose.numpy()
    assert np.abs(got[:, :3] - wrist[:, :3]).max() < 1e-4
    assert rot_err(got).max() < 1e-4
    # hand-computed hinges (rest = palm down): palm down (0, 0, 0); sideways (0, 0, pi/2);
    # world-y pitch 0.5 after rest is ry = 0.5, then world-z yaw 2.1 is rx = -2.1 (rest x = -z)
    hinges = world.state.joint_q.numpy().reshape(n, -1)[:, L.wrist_q + 3:L.wrist_q + 6]
    assert np.allclose(hinges, [[0, 0, 0], [0, 0, np.pi / 2], [-2.1, 0.5, 0]], atol=1e-4)
    assert np.allclose(world.actions.numpy()[:, :6], 0.0)  # reset wrote the holding action
    for _ in range(15):  # 0.5 s on zero wrist residuals
        world.step()
    got = world.wrist_pose.numpy()
    assert world.diverged.numpy().tolist() == [0] * n
    # gravity-compensated hand in free air on PD targets equal to the reset pose: it stays
    # (measured drift ~1e-6 m / rad)
    assert np.abs(got[:, :3] - wrist[:, :3]).max() < 1e-3
    assert rot_err(got).max() < 1e-3


def test_bench_sim_solver_overrides_and_smoke(tmp_path):
    """The world benchmark's --sim overrides are typed and checked, and a 2-world CPU run writes
    a row per substep count with ours and bare rates and the overrides it ran with."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(repo / "experiments"))
    try:
        import bench_sim
    finally:
        sys.path.pop(0)
    assert bench_sim.sim_overrides(["iterations=10", "multiccd=false", "cone=pyramidal", "friction=0.8"]) == {
        "iterations": 10, "multiccd": False, "cone": "pyramidal", "friction": 0.8}
    for bad in (["world_count=3"], ["nonsense=1"], ["multiccd=maybe"], ["iterations"]):
        with pytest.raises(SystemExit):
            bench_sim.sim_overrides(bad)
    out = tmp_path / "sim.json"
    subprocess.run([sys.executable, str(repo / "experiments" / "bench_sim.py"), "--device", "cpu", "--worlds", "2",
                    "--substeps", "2", "--steps", "2", "--hands", "inspire", "--sim", "iterations=5",
                    "--out", str(out)], check=True, capture_output=True, timeout=600)
    rows = json.loads(out.read_text())
    assert len(rows) == 1 and rows[0]["sim_overrides"] == {"iterations": 5}
    assert rows[0]["ours_env_steps_per_s"] > 0 and rows[0]["bare_env_steps_per_s"] > 0


def _palm_on_sphere(world, w):
    """Reset world ``w`` palm down with the open palm pressing 4 mm into the top of its resting
    sphere (hand geometry of test_closing_fingers_touch_the_object) and step once; returns the
    read-out (wrist pose, finger q, object pose) of every world after the step."""
    n = world.cfg.world_count
    r = world.objects[1].rest_height * world.randomization.shape_scale[w]
    # sphere centre 6.1 cm along the palm normal clears the open palm; 2 cm closer it touches
    wrist_pos = np.array([0.0, 0.0, r]) - np.array([0.12, 0.0, -(0.061 - 0.024)])
    wrist = np.tile([*wrist_pos, *PALM_DOWN], (n, 1))
    fq = np.tile(np.clip(0.0, world.layout.finger_lower, world.layout.finger_upper), (n, 1))
    obj = np.tile([0, 0, r, 0, 0, 0, 1.0], (n, 1))
    mask = np.zeros(n, bool)
    mask[w] = True
    world.reset(mask, wrist, fq, obj)
    world.step()
    return world.wrist_pose.numpy().copy(), world.joint_q.numpy().copy(), world.object_pose.numpy().copy()


def test_contacts_after_a_reset_describe_the_new_state(world):
    """A reset's read-out C comes from the new state, not from the last physics step: a world in
    hand-object contact reset to a start with the hand far from the object reads no contact at
    once, and a world reset from a contact-free state straight into contact reads the contact."""
    w = 1
    _home(world)
    touch_wrist, touch_fq, touch_obj = _palm_on_sphere(world, w)
    touching = world.contacts.numpy()[w].copy()
    palm = world.contact_body_names.index("palm")
    assert touching[palm] == 1 and world.contacts.numpy()[[0, 2]].sum() == 0
    _home(world)  # palm 30 cm up, open fingers
    assert world.contacts.numpy().sum() == 0
    world.step()
    assert world.contacts.numpy().sum() == 0
    world.reset(np.array([False, True, False]), touch_wrist, touch_fq, touch_obj)
    got = world.contacts.numpy()
    assert got[w, palm] == 1, got[w]
    assert got[[0, 2]].sum() == 0


def test_wrist_velocity_round_trips_through_reset(world):
    """`wrist_vel` is the palm's world twist: a reset given one reads it back (every hinge
    configuration of test_reset_and_hold_palm_down_and_sideways' kind), and it matches a
    finite-difference oracle of the palm frame over one physics step."""
    from scipy.spatial.transform import Rotation

    n, L = world.cfg.world_count, world.layout
    rots = [Rotation.from_quat(PALM_DOWN), Rotation.from_quat(PALM_DOWN) * Rotation.from_euler("z", 2.5),
            Rotation.from_euler("z", 2.1) * Rotation.from_euler("y", 0.5) * Rotation.from_quat(PALM_DOWN)]
    wrist = np.array([[0.02, -0.03, 0.3, *r.as_quat()] for r in rots])
    fq = np.tile(np.clip(0.0, L.finger_lower, L.finger_upper), (n, 1))
    obj = np.zeros((n, 7)); obj[:, 6] = 1.0
    obj[:, 2] = np.array([world.objects[i].rest_height for i in world.object_index]) * world.randomization.shape_scale
    twist = np.random.default_rng(2).uniform(-0.5, 0.5, (n, 6)).astype(np.float32)
    world.reset(np.ones(n, bool), wrist, fq, obj, wrist_vel=twist)
    np.testing.assert_allclose(world.wrist_vel.numpy(), twist, atol=1e-5)
    # oracle: the palm frame moved with joint rates qd for dt (coordinates q + qd dt, by FK)
    dt = 1e-4
    q = world.state.joint_q.numpy().reshape(n, -1).astype(np.float64)
    qd = world.state.joint_qd.numpy().reshape(n, -1).astype(np.float64)
    wq = slice(L.wrist_q, L.wrist_q + 6)
    parent = Rotation.from_quat(L.wrist_X_p[3:])

    def palm(c):
        return (parent.apply(c[:3]) + L.wrist_X_p[:3],
                parent * Rotation.from_euler("x", c[3]) * Rotation.from_euler("y", c[4]) * Rotation.from_euler("z", c[5]))

    for w in range(n):
        (p0, r0), (p1, r1) = palm(q[w, wq]), palm(q[w, wq] + qd[w, wq] * dt)
        np.testing.assert_allclose((p1 - p0) / dt, twist[w, :3], atol=1e-4)
        np.testing.assert_allclose((r1 * r0.inv()).as_rotvec() / dt, twist[w, 3:], atol=1e-3)
    world.reset(np.ones(n, bool), wrist, fq, obj)  # default: at rest
    np.testing.assert_allclose(world.wrist_vel.numpy(), 0.0, atol=1e-7)
