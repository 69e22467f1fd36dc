"""Reference format: round trip, every bad-input case, velocities, processing, quality."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation, Slerp

from dexplore.data import (
    Reference,
    ReferenceError,
    QualityThresholds,
    angular_velocity,
    linear_velocity,
    load_reference,
    mirror,
    quality_report,
    resample,
    save_reference,
    trim,
    trim_seconds,
)
from dexplore.data.rotations import quat_mul, quat_slerp, quat_to_matrix
from dexplore.data.synthetic.hand_model import RIGHT_HAND, HandModel, hand_fk

KNOWN = ["ball"]


def make_ref(t: int = 10, fps: float = 30.0, seed: int = 0, **kw) -> Reference:
    rng = np.random.default_rng(seed)
    rot = Rotation.random(t * 16, random_state=seed).as_quat().reshape(t, 16, 4)
    args = dict(
        name="seq",
        keypoints=rng.normal(size=(t, 21, 3)) * 0.1,
        joint_rotations=rot,
        object_pos=rng.normal(size=(t, 3)) * 0.1,
        object_quat=Rotation.random(t, random_state=seed + 1).as_quat(),
        object_id="ball",
        fps=fps,
    )
    args.update(kw)
    return Reference(**args)


def test_round_trip(tmp_path):
    ref = make_ref(meta={"split": "train", "k": [1, 2]})
    path = save_reference(ref, tmp_path / "a")
    assert path.name == "a.npz"
    back = load_reference(path, known_objects=KNOWN)
    for key in ("keypoints", "joint_rotations", "object_pos", "object_quat"):
        np.testing.assert_array_equal(getattr(back, key), getattr(ref, key))
        assert getattr(back, key).dtype == np.float32
    assert (back.name, back.object_id, back.fps, back.side, back.meta, back.version) == ("seq", "ball", 30.0, "right", ref.meta, 1)
    assert back.num_frames == 10 and back.duration == pytest.approx(9 / 30)
    # loadable without pickles
    with np.load(path, allow_pickle=False) as d:
        assert int(d["version"]) == 1


def test_mesh_path_object_relative_to_file(tmp_path):
    trimesh.creation.box((0.1, 0.1, 0.1)).export(tmp_path / "obj.stl")
    save_reference(make_ref(object_id="obj.stl"), tmp_path / "r.npz")
    assert load_reference(tmp_path / "r.npz", known_objects=KNOWN).object_id == "obj.stl"


def _write_raw(path, **changes):
    ref = make_ref()
    data = dict(
        version=np.int64(1), name=np.str_("seq"), side=np.str_("right"), fps=np.float64(30.0), object_id=np.str_("ball"),
        meta=np.str_("{}"), keypoints=ref.keypoints, joint_rotations=ref.joint_rotations, object_pos=ref.object_pos,
        object_quat=ref.object_quat,
    )
    for k, v in changes.items():
        if v is None:
            data.pop(k)
        else:
            data[k] = v
    np.savez(path, **data)
    return path


BAD = {
    "wrong keypoint shape": (dict(keypoints=np.zeros((10, 20, 3), np.float32)), "keypoints must have shape"),
    "NaN": (dict(object_pos=np.full((10, 3), np.nan, np.float32)), "NaN/Inf"),
    "Inf": (dict(keypoints=np.full((10, 21, 3), np.inf, np.float32)), "NaN/Inf"),
    "non-unit quaternion": (dict(object_quat=np.tile([0.0, 0.0, 0.0, 1.01], (10, 1))), "non-unit quaternion"),
    "missing fps": (dict(fps=None), "missing keys"),
    "zero fps": (dict(fps=np.float64(0.0)), "fps must be"),
    "negative fps": (dict(fps=np.float64(-30.0)), "fps must be"),
    "unknown object": (dict(object_id=np.str_("teapot")), "unknown object 'teapot'"),
    "empty": (
        dict(keypoints=np.zeros((0, 21, 3)), joint_rotations=np.zeros((0, 16, 4)), object_pos=np.zeros((0, 3)), object_quat=np.zeros((0, 4))),
        "empty sequence",
    ),
    "unsupported version": (dict(version=np.int64(99)), "unsupported format version"),
    "mismatched frames": (dict(object_pos=np.zeros((9, 3), np.float32)), "frame counts differ"),
    "bad meta": (dict(meta=np.str_("{not json")), "meta is not valid JSON"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_file_names_file_and_problem(tmp_path, case):
    changes, message = BAD[case]
    path = _write_raw(tmp_path / "bad.npz", **changes)
    with pytest.raises(ReferenceError, match=message) as info:
        load_reference(path, known_objects=KNOWN)
    assert str(path) in str(info.value)


def test_truncated_and_corrupt_files(tmp_path):
    good = _write_raw(tmp_path / "good.npz")
    blob = good.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(blob[: len(blob) // 2])
    (tmp_path / "junk.npz").write_bytes(b"not a zip file at all")
    for name in ("trunc.npz", "junk.npz", "missing.npz"):
        with pytest.raises(ReferenceError, match=name):
            load_reference(tmp_path / name, known_objects=KNOWN)


def test_constructor_rejects_bad_side_and_meta():
    with pytest.raises(ReferenceError, match="side"):
        make_ref(side="middle")
    with pytest.raises(ReferenceError, match="JSON"):
        make_ref(meta={"a": object()})


def test_velocities_match_analytic():
    fps = 50.0
    t = np.arange(20) / fps
    pos = np.stack([t**2, 3 * t, np.zeros_like(t)], axis=1)
    v = linear_velocity(pos, fps)
    # central differences are exact for quadratics inside the range
    np.testing.assert_allclose(v[1:-1], np.stack([2 * t, np.full_like(t, 3), 0 * t], 1)[1:-1], atol=1e-9)
    omega = np.array([0.3, -1.2, 2.0])
    q = Rotation.from_rotvec(t[:, None] * omega).as_quat()
    q[::3] *= -1  # the sign of a stored quaternion must not matter
    np.testing.assert_allclose(angular_velocity(q, fps), np.tile(omega, (20, 1)), atol=1e-9)
    # body frame: for a constant axis the local and world rates agree
    np.testing.assert_allclose(angular_velocity(q, fps, local=True), np.tile(omega, (20, 1)), atol=1e-9)


def test_rotation_helpers_against_scipy():
    a, b = Rotation.random(5, random_state=1), Rotation.random(5, random_state=2)
    np.testing.assert_allclose(quat_to_matrix(quat_mul(a.as_quat(), b.as_quat())), (a * b).as_matrix(), atol=1e-12)
    u = np.linspace(0, 1, 5)
    ours = quat_slerp(np.tile(a[0].as_quat(), (5, 1)), np.tile(b[0].as_quat(), (5, 1)), u)
    ref = Slerp([0, 1], Rotation.concatenate([a[0], b[0]]))(u).as_matrix()
    np.testing.assert_allclose(quat_to_matrix(ours), ref, atol=1e-9)


def test_resample_linear_and_slerp_exact():
    fps_in, t_in = 120.0, 121  # 1 s
    tt = np.arange(t_in) / fps_in
    kp = np.zeros((t_in, 21, 3)) + (0.1 * tt)[:, None, None]
    omega = np.array([0.0, 0.0, 1.5])
    q = Rotation.from_rotvec(tt[:, None] * omega).as_quat()
    ref = make_ref(t_in, fps_in, keypoints=kp, object_quat=q, object_pos=np.zeros((t_in, 3)))
    out = resample(ref, 30.0)
    assert out.num_frames == 31 and out.fps == 30.0 and out.meta["source_fps"] == 120.0
    to = np.arange(31) / 30.0
    np.testing.assert_allclose(out.keypoints[:, 5, 0], 0.1 * to, atol=1e-6)
    np.testing.assert_allclose(Rotation.from_quat(out.object_quat).as_rotvec(), to[:, None] * omega, atol=1e-5)
    # 120 -> 30 Hz hits input frames exactly: joint rotations equal every 4th input frame
    np.testing.assert_allclose(np.abs(np.sum(out.joint_rotations * ref.joint_rotations[::4], -1)), 1.0, atol=1e-5)
    # upsampling between two frames: slerp midpoint
    up = resample(ref, 240.0)
    assert up.num_frames == 241
    np.testing.assert_allclose(Rotation.from_quat(up.object_quat[1]).as_rotvec(), omega / 240.0, atol=1e-5)


def test_trim():
    ref = make_ref(30)
    a = trim(ref, 5, 15)
    assert a.num_frames == 10
    np.testing.assert_array_equal(a.keypoints, ref.keypoints[5:15])
    b = trim_seconds(ref, 0.1, 0.2)  # frames 3..6 at 30 Hz
    np.testing.assert_array_equal(b.object_pos, ref.object_pos[3:7])
    with pytest.raises(ReferenceError, match="empty"):
        trim(ref, 20, 10)
    with pytest.raises(ReferenceError, match="no frame"):
        trim_seconds(ref, 5.0, 6.0)


def test_mirror_reflects_scene_and_left_fk_reproduces_it():
    rng = np.random.default_rng(3)
    t = 4
    params = rng.uniform(0.0, 1.0, size=(t, 5, 4))
    rot = RIGHT_HAND.local_rotations(params)
    rot[:, 0] = Rotation.random(t, random_state=4).as_quat()
    wrist = rng.normal(size=(t, 3)) * 0.1
    kp = hand_fk(RIGHT_HAND, wrist, rot)
    ref = make_ref(t, keypoints=kp, joint_rotations=rot)
    m = mirror(ref)
    s = np.diag([1.0, -1.0, 1.0])
    assert m.side == "left" and m.meta["mirrored"] is True
    np.testing.assert_allclose(m.keypoints, kp @ s, atol=1e-6)
    np.testing.assert_allclose(m.object_pos, ref.object_pos @ s, atol=1e-7)
    np.testing.assert_allclose(quat_to_matrix(m.object_quat), s @ quat_to_matrix(ref.object_quat) @ s, atol=1e-6)
    # the left MANO-style model with the mirrored rotations gives the mirrored keypoints
    left = HandModel.mano("left")
    np.testing.assert_allclose(hand_fk(left, m.keypoints[:, 0], m.joint_rotations), m.keypoints, atol=1e-5)
    back = mirror(m)
    assert back.side == "right" and back.name == ref.name
    np.testing.assert_allclose(np.abs(np.sum(back.joint_rotations * ref.joint_rotations, -1)), 1.0, atol=1e-5)


def test_quality_report_against_hand_computed_figures():
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.05)
    t, fps = 40, 30.0
    tt = np.arange(t) / fps
    # keypoints far away (no contact), moving as x = a t^3: third difference * fps^3 = 6a exactly
    a = 0.5
    kp = np.zeros((t, 21, 3)) + np.array([1.0, 0.0, 0.0])
    kp[:, :, 1] = a * tt[:, None] ** 3
    # frame 10: the wrist 1 cm inside the sphere (at 4 cm from the centre)
    kp[10, 0] = [0.04, 0.0, 0.0]
    obj = np.zeros((t, 3))
    obj[20:, 0] = 0.1 * (tt[20:] - tt[20])  # the object moves at 0.1 m/s from frame 20
    ref = make_ref(t, fps, keypoints=kp, object_pos=obj, object_quat=np.tile([0, 0, 0, 1.0], (t, 1)))
    rep = quality_report(ref, mesh)
    assert rep.max_penetration == pytest.approx(0.01, abs=5e-4)  # icosphere facets sit inside r
    assert rep.mean_penetration == pytest.approx(rep.max_penetration / t, rel=1e-6)
    # without the inside point, the jitter is exactly 6a
    kp_clean = kp.copy()
    kp_clean[10, 0] = kp[10, 1]
    rep_clean = quality_report(make_ref(t, fps, keypoints=kp_clean, object_pos=obj, object_quat=np.tile([0, 0, 0, 1.0], (t, 1))), mesh)
    assert rep_clean.jitter == pytest.approx(6 * a, rel=1e-4)
    assert rep_clean.max_penetration == 0.0
    # x = 0 up to frame 20, then 0.1 m/s: the central difference is 0.05 m/s > 0.03 at frame
    # 20 and 0.1 after, 0 before, so frames 20..39 move, with no fingertip near
    assert rep_clean.no_contact_motion == pytest.approx(20 / t)
    assert rep_clean.contact_fraction == 0.0
    assert not rep_clean.passes()
    assert rep_clean.passes(QualityThresholds(no_contact_motion=0.6))
    assert any("max_penetration" in f for f in rep.failures(QualityThresholds(max_penetration=0.005)))
