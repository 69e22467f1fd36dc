"""Rollout record: building meshes from a Newton model, npz round trip, bad-file errors.

``toy_rollout`` (also used by the viewer and export tests) is a kinematic rollout of a
small capsule hand closing around a box: body poses from Newton's FK, meshes from the
model's shapes, a reference skeleton and ghost object offset from the robot.
"""

from __future__ import annotations

import functools
import zipfile

import numpy as np
import pytest

from dexplore.viewer import Rollout, RolloutError, geometry_from_model, load_rollout_npz, save_rollout_npz

_FINGER = """<body name="{n}_prox" pos="{p}"><joint name="{n}_j0" type="hinge" axis="1 0 0" range="-1.6 1.6"/>
<geom type="capsule" fromto="0 0 0 0 0 -0.04" size="{r0}"/>
<body name="{n}_dist" pos="0 0 -0.04"><joint name="{n}_j1" type="hinge" axis="1 0 0" range="-1.6 1.6"/>
<geom type="capsule" fromto="0 0 0 0 0 -0.03" size="{r1}"/></body></body>"""
TOY_MJCF = f"""<mujoco model="toyhand"><compiler angle="radian"/><worldbody>
<body name="palm" pos="0 0 0.16"><joint name="wrist_z" type="slide" axis="0 0 1" range="-0.3 0.3"/>
<geom name="palm_geom" type="box" size="0.04 0.05 0.01"/>
{_FINGER.format(n="f0", p="0.02 0.04 -0.01", r0=0.008, r1=0.007)}
{_FINGER.format(n="f1", p="-0.02 0.04 -0.01", r0=0.008, r1=0.007)}
{_FINGER.format(n="th", p="0 -0.045 -0.01", r0=0.009, r1=0.008)}
</body></worldbody></mujoco>"""


@functools.lru_cache(maxsize=None)
def toy_model():
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    import newton
    import trimesh

    b = newton.ModelBuilder()
    b.add_mjcf(TOY_MJCF)
    tm = trimesh.creation.box((0.05, 0.05, 0.05))
    obj = b.add_body(xform=wp.transform((0, 0, 0.025), wp.quat_identity()), label="object")
    b.add_shape_mesh(obj, mesh=newton.Mesh(tm.vertices, tm.faces.flatten()))
    return b.finalize(device="cpu")


def toy_rollout(T: int = 40, fps: float = 30.0) -> Rollout:
    """Hand lowers (wrist_z 0 -> -0.06 m) and curls its fingers around a 5 cm box, then
    lifts it 4 cm; the reference is the same motion shifted 1 cm in x."""
    import newton
    import warp as wp

    model = toy_model()
    state = model.state()
    B = model.body_count - 1
    s = np.linspace(0.0, 1.0, T)
    close = np.clip(s * 2.0, 0.0, 1.0)
    lift = np.clip(s * 2.0 - 1.0, 0.0, 1.0) * 0.04
    q = np.zeros((T, model.joint_coord_count), np.float32)
    q[:, 0] = -0.06 * close + lift
    q[:, [1, 2, 3, 4]] = -0.35 * close[:, None]          # f0, f1 curl toward -y
    q[:, [5, 6]] = 0.35 * close[:, None]                 # thumb curls toward +y
    q[:, 7:10] = (0.0, 0.0, 0.025)
    q[:, 9] += lift
    q[:, 13] = 1.0                                       # object quat w
    body = np.zeros((T, model.body_count, 7), np.float32)
    for t in range(T):
        state.joint_q.assign(q[t])
        newton.eval_fk(model, state.joint_q, state.joint_qd, state)
        body[t] = state.body_q.numpy()
    names = tuple(lbl.rsplit("/", 1)[-1] for lbl in model.body_label[:B])
    contacts = np.zeros((T, B), bool)
    contacts[:, [2, 4, 6]] = close[:, None] > 0.9        # distal links touch once closed
    ref_obj = body[:, B].copy()
    ref_obj[:, 0] += 0.01
    # Reference skeleton: wrist at the palm, three fingers along the robot's links, two more
    # fingers interpolated between them, shifted like the ghost object.
    kp = np.zeros((T, 21, 3), np.float32)
    kp[:, 0] = body[:, 0, :3] + (0, 0, 0.01)
    chains = {1: (5, 6), 5: (1, 2), 9: (3, 4)}
    for start, (prox, dist) in chains.items():
        kp[:, start] = body[:, prox, :3]
        kp[:, start + 1] = body[:, dist, :3]
        kp[:, start + 2] = (body[:, dist, :3] * 2 + kp[:, start + 1]) / 3 + (0, 0, -0.01)
        kp[:, start + 3] = body[:, dist, :3] + (0, 0, -0.03)
    kp[:, 13:17] = kp[:, 9:13] + (-0.02, 0, 0)
    kp[:, 17:21] = kp[:, 9:13] + (-0.04, 0, 0)
    kp[:, :, 0] += 0.01
    err = np.linalg.norm(body[:, B, :3] - ref_obj[:, :3], axis=1)
    rewards = np.stack([np.exp(-50 * err), 0.5 * close], axis=1)
    scopes = np.stack([0.05 - 0.03 * s, np.full(T, 0.02), np.full(T, 0.3)], axis=1)
    return Rollout(
        sequence_name="toy_grasp", hand_name="toyhand", object_name="box5cm", fps=fps,
        body_names=names, body_pose=body[:, :B], joint_q=q[:, :7], object_pose=body[:, B],
        ref_keypoints=kp, ref_object_pose=ref_obj, contacts=contacts,
        reward_names=("object_pos", "contact"), reward_terms=rewards,
        scope_names=("object_pos", "fingertip_pos", "object_rot"), scope_envelopes=scopes,
        world_index=0,
        geometry=geometry_from_model(model, range(B), object_body=B),
    ).validate()


def test_geometry_from_model_matches_shapes():
    """Palm box (half extents 4 x 5 x 1 cm) gives 8 distinct corners at +-hx, +-hy, +-hz;
    each capsule link's mesh spans its fromto segment plus its radius."""
    r = toy_rollout(T=2)
    v, f = r.geometry.body_meshes[0]
    np.testing.assert_allclose(np.unique(np.round(np.abs(v), 6), axis=0), [[0.04, 0.05, 0.01]], atol=1e-6)
    v, _ = r.geometry.body_meshes[1]                     # f0_prox: segment z in [-0.04, 0], r 8 mm
    assert v[:, 2].min() == pytest.approx(-0.048, abs=1e-4)
    assert v[:, 2].max() == pytest.approx(0.008, abs=1e-4)
    assert np.abs(v[:, :2]).max() == pytest.approx(0.008, abs=1e-4)
    ov, of = r.geometry.object_mesh
    np.testing.assert_allclose(np.abs(ov).max(axis=0), 0.025, atol=1e-6)
    assert len(of) == 12


def test_npz_round_trip(tmp_path):
    r = toy_rollout(T=12)
    path = save_rollout_npz(r, tmp_path / "sub" / "r.npz")
    back = load_rollout_npz(path)
    for name in ("body_pose", "joint_q", "object_pose", "ref_keypoints", "ref_object_pose",
                 "contacts", "reward_terms", "scope_envelopes"):
        np.testing.assert_array_equal(getattr(back, name), getattr(r, name))
        assert getattr(back, name).dtype == (bool if name == "contacts" else np.float32)
    for (v0, f0), (v1, f1) in zip(r.geometry.body_meshes, back.geometry.body_meshes):
        np.testing.assert_array_equal(v0, v1)
        np.testing.assert_array_equal(f0, f1)
    assert back.body_names == r.body_names and back.scope_names == r.scope_names
    assert back.fps == 30.0 and back.world_index == 0
    assert (back.sequence_name, back.hand_name, back.object_name) == ("toy_grasp", "toyhand", "box5cm")
    with np.load(path, allow_pickle=False) as z:   # no object arrays anywhere
        assert all(z[k].dtype != object for k in z.files)


def test_npz_without_geometry_or_rewards(tmp_path):
    import dataclasses

    r = dataclasses.replace(toy_rollout(T=3), geometry=None, reward_names=(), reward_terms=None,
                            scope_names=(), scope_envelopes=None)
    back = load_rollout_npz(save_rollout_npz(r, tmp_path / "bare.npz"))
    assert back.geometry is None and back.reward_terms.shape == (3, 0)


def test_bad_files_name_the_file(tmp_path):
    with pytest.raises(RolloutError, match="missing.npz: no such file"):
        load_rollout_npz(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_text("not a zip")
    with pytest.raises(RolloutError, match="junk.npz: not a rollout .npz"):
        load_rollout_npz(junk)
    other = tmp_path / "other.npz"
    np.savez(other, a=np.zeros(3))
    with pytest.raises(RolloutError, match=r"other.npz: not a rollout file, missing arrays \['body_names'"):
        load_rollout_npz(other)
    good = save_rollout_npz(toy_rollout(T=4), tmp_path / "good.npz")
    with np.load(good) as z:
        arrays = dict(z)
    arrays["object_pose"] = arrays["object_pose"][:3]
    np.savez(tmp_path / "short.npz", **arrays)
    with pytest.raises(RolloutError, match="short.npz: .* 4 frames, object_pose has 3"):
        load_rollout_npz(tmp_path / "short.npz")
    arrays = dict(np.load(good))
    arrays["ref_keypoints"][1, 3, 0] = np.nan
    np.savez(tmp_path / "nan.npz", **arrays)
    with pytest.raises(RolloutError, match="nan.npz: ref_keypoints contains NaN"):
        load_rollout_npz(tmp_path / "nan.npz")
    arrays = dict(np.load(good))
    arrays["format_version"] = np.array(99)
    np.savez(tmp_path / "v99.npz", **arrays)
    with pytest.raises(RolloutError, match="v99.npz: rollout format version 99"):
        load_rollout_npz(tmp_path / "v99.npz")
    # a truncated archive (interrupted write)
    data = good.read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(RolloutError, match="cut.npz"):
        load_rollout_npz(tmp_path / "cut.npz")
    assert zipfile.is_zipfile(good)


def test_validate_rejects_inconsistent_shapes():
    import dataclasses

    r = toy_rollout(T=3)
    with pytest.raises(RolloutError, match=r"body_pose has shape \(3, 7, 6\)"):
        dataclasses.replace(r, body_pose=r.body_pose[..., :6]).validate()
    with pytest.raises(RolloutError, match=r"contacts has shape"):
        dataclasses.replace(r, contacts=r.contacts[:, :2]).validate()
    with pytest.raises(RolloutError, match="fps must be positive"):
        dataclasses.replace(r, fps=0.0).validate()
    with pytest.raises(RolloutError, match="duplicate entries in body_names"):
        dataclasses.replace(r, body_names=("a",) * 7).validate()
