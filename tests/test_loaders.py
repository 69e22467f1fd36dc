"""GRAB and TACO loaders on small files written in those datasets' layouts.

MANO forward kinematics is exercised with a tiny stand-in MANO model (778 vertices, one-hot
joint regressor, every vertex bound to the wrist): not the real MANO, but it follows the
MANO pickle layout smplx reads, so the loaders' wiring (joint order, tip vertices, global
rotation, translation, resampling, table shift) is checked against a NumPy oracle."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from dexplore.data import ReferenceError
from dexplore.data.loaders import ManoUnavailableError, load_grab, load_taco, read_grab, read_taco_hand, read_taco_object
from dexplore.data.loaders.taco import mesh_unit_scale
from dexplore.data.loaders.mano import MANO_TIP_VERTICES, MANO_TO_21

T = 13  # 120 Hz frames -> 4 frames at 30 Hz (0, 4, 8, 12)
PARENTS = [-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14]


def fake_mano(folder, seed=0):
    """A MANO_RIGHT.pkl in MANO's layout with a random template (see module docstring)."""
    rng = np.random.default_rng(seed)
    v = rng.normal(scale=0.05, size=(778, 3))
    j_reg = np.zeros((16, 778))
    j_reg[np.arange(16), np.arange(16)] = 1.0  # joint j sits on vertex j
    weights = np.zeros((778, 16))
    weights[:, 0] = 1.0
    kintree = np.array([[4294967295] + PARENTS[1:], list(range(16))], dtype=np.int64)
    data = dict(
        v_template=v, shapedirs=np.zeros((778, 3, 10)), posedirs=np.zeros((778, 3, 135)), J_regressor=j_reg,
        weights=weights, kintree_table=kintree, f=np.array([[0, 1, 2], [2, 3, 0]]), hands_components=np.eye(45),
        hands_mean=np.zeros(45),
    )
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "MANO_RIGHT.pkl", "wb") as f:
        pickle.dump(data, f)
    return v


def expected_keypoints(v, orient, transl):
    """MANO with zero finger pose and all skin on the wrist: every point turns rigidly
    about joint 0 (= vertex 0), then translates."""
    pts = np.concatenate([v[:16], v[list(MANO_TIP_VERTICES["right"])]])[list(MANO_TO_21)]
    r = Rotation.from_rotvec(orient)
    return np.stack([r[i].apply(pts - v[0]) + v[0] + transl[i] for i in range(len(orient))])


def write_grab(root, n_comps=6, table_z=0.75, framerate=120.0):
    rng = np.random.default_rng(1)
    path = root / "grab" / "s1" / "mug_lift_1.npz"
    path.parent.mkdir(parents=True)
    obj_mesh = root / "tools" / "object_meshes" / "contact_meshes" / "mug.ply"
    obj_mesh.parent.mkdir(parents=True)
    trimesh.creation.box((0.05, 0.05, 0.08)).export(obj_mesh)
    orient = rng.normal(scale=0.5, size=(T, 3))
    data = dict(
        gender="male", sbj_id="s1", obj_name="mug", motion_intent="lift", framerate=framerate, n_frames=T, n_comps=n_comps,
        rhand={"params": {"global_orient": orient, "hand_pose": np.zeros((T, n_comps)), "transl": rng.normal(size=(T, 3)),
                          "fullpose": np.zeros((T, 45))}, "vtemp": None},
        object={"params": {"global_orient": rng.normal(size=(T, 3)), "transl": rng.normal(size=(T, 3)) + [0, 0, 0.8]},
                "object_mesh": "tools/object_meshes/contact_meshes/mug.ply"},
        table={"params": {"global_orient": np.zeros((T, 3)), "transl": np.tile([0.0, 0.0, table_z], (T, 1))},
               "table_mesh": "tools/object_meshes/contact_meshes/table.ply"},
    )
    # GRAB stores each group as a 0-d object array
    np.savez(path, **{k: np.array(v, dtype=object) for k, v in data.items()})
    return path, data


def test_read_grab_parses_layout(tmp_path):
    path, data = write_grab(tmp_path)
    seq = read_grab(path)
    assert (seq.obj_name, seq.framerate, seq.n_frames, seq.n_comps) == ("mug", 120.0, T, 6)
    np.testing.assert_array_equal(seq.object_transl, data["object"]["params"]["transl"])
    np.testing.assert_array_equal(seq.object_orient, data["object"]["params"]["global_orient"])
    np.testing.assert_array_equal(seq.table_transl[:, 2], 0.75)
    assert seq.object_mesh.endswith("mug.ply") and set(seq.hands) == {"right"}


def test_grab_without_mano_files_says_what_to_provide(tmp_path):
    path, _ = write_grab(tmp_path)
    for kwargs in ({}, {"mano_model_dir": tmp_path / "nowhere"}):
        with pytest.raises(ManoUnavailableError, match="mano.is.tue.mpg.de") as info:
            load_grab(path, **kwargs)
        assert "MANO_RIGHT.pkl" in str(info.value) and "mano_model_dir" in str(info.value) and str(path) in str(info.value)


def test_grab_bad_files(tmp_path):
    (tmp_path / "junk.npz").write_bytes(b"garbage")
    with pytest.raises(ReferenceError, match="junk.npz"):
        read_grab(tmp_path / "junk.npz")
    path, data = write_grab(tmp_path / "a")
    data["object"]["params"]["transl"] = np.zeros((T - 1, 3))
    np.savez(path, **{k: np.array(v, dtype=object) for k, v in data.items()})
    with pytest.raises(ReferenceError, match="object.params.transl"):
        read_grab(path)
    path, data = write_grab(tmp_path / "b", framerate=0.0)
    with pytest.raises(ReferenceError, match="framerate"):
        read_grab(path)


def test_grab_fk_path_with_stand_in_mano(tmp_path):
    pytest.importorskip("smplx")
    v = fake_mano(tmp_path / "mano")
    path, data = write_grab(tmp_path / "grab_root")
    ref = load_grab(path, mano_model_dir=tmp_path / "mano")
    assert ref.fps == 30.0 and ref.num_frames == 4 and ref.side == "right"
    hp = data["rhand"]["params"]
    # table transl z 0.75 (no table mesh) becomes z = 0
    exp = expected_keypoints(v, hp["global_orient"], hp["transl"])[::4] - [0, 0, 0.75]
    np.testing.assert_allclose(ref.keypoints, exp, atol=1e-5)
    np.testing.assert_allclose(Rotation.from_quat(ref.joint_rotations[:, 0]).as_rotvec(), hp["global_orient"][::4], atol=1e-5)
    np.testing.assert_allclose(ref.joint_rotations[:, 1:, 3], 1.0, atol=1e-6)  # flat hand
    op = data["object"]["params"]
    np.testing.assert_allclose(ref.object_pos, op["transl"][::4] - [0, 0, 0.75], atol=1e-6)
    np.testing.assert_allclose(Rotation.from_quat(ref.object_quat).as_matrix(), Rotation.from_rotvec(op["global_orient"][::4]).as_matrix(), atol=1e-5)
    assert ref.object_id.endswith("mug.ply") and ref.meta["table_top"] == 0.75
    mapped = load_grab(path, mano_model_dir=tmp_path / "mano", object_map={"mug": "mug"})
    assert mapped.object_id == "mug"


def write_taco(root, n=6, seed=2):
    rng = np.random.default_rng(seed)
    trip, seq = "(stir, spoon, bowl)", "20231105_001"
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    poses[:, :3, 3] = rng.normal(size=(n, 3))
    (root / "Object_Poses" / trip / seq).mkdir(parents=True)
    np.save(root / "Object_Poses" / trip / seq / "tool_081.npy", poses)
    (root / "Object_Models").mkdir()
    trimesh.creation.box((10.0, 4.0, 2.0)).export(root / "Object_Models" / "081_cm.obj")
    hand = root / "Hand_Poses" / trip / seq
    hand.mkdir(parents=True)
    pose = np.zeros((n, 48))
    pose[:, :3] = rng.normal(scale=0.4, size=(n, 3))
    trans = rng.normal(size=(n, 3))
    with open(hand / "right_hand.pkl", "wb") as f:
        pickle.dump({i: {"hand_pose": pose[i], "hand_trans": trans[i]} for i in range(n)}, f)
    with open(hand / "right_hand_shape.pkl", "wb") as f:
        pickle.dump({"hand_shape": np.zeros(10)}, f)
    return trip, seq, poses, pose, trans


def test_taco_object_part(tmp_path):
    trip, seq, poses, _, _ = write_taco(tmp_path)
    pos, quat, mesh_path, model_id = read_taco_object(tmp_path, trip, seq, mesh_dir=tmp_path / "meshes")
    assert model_id == "081"
    np.testing.assert_allclose(pos, poses[:, :3, 3])
    np.testing.assert_allclose(Rotation.from_quat(quat).as_matrix(), poses[:, :3, :3], atol=1e-9)
    np.testing.assert_allclose(trimesh.load(mesh_path).extents, [0.1, 0.04, 0.02], atol=1e-9)  # cm -> m
    np.save(tmp_path / "Object_Poses" / trip / seq / "tool_081.npy", np.zeros((3, 3, 3)))
    with pytest.raises(ReferenceError, match=r"shape \(T, 4, 4\)"):
        read_taco_object(tmp_path, trip, seq, mesh_dir=tmp_path / "meshes")


def test_taco_needs_mano_and_runs_with_stand_in(tmp_path):
    trip, seq, poses, pose, trans = write_taco(tmp_path / "taco")
    with pytest.raises(ManoUnavailableError, match="mano_model_dir"):
        load_taco(tmp_path / "taco", trip, seq, mesh_dir=tmp_path / "m")
    pytest.importorskip("smplx")
    v = fake_mano(tmp_path / "mano")
    ref = load_taco(tmp_path / "taco", trip, seq, mano_model_dir=tmp_path / "mano", mesh_dir=tmp_path / "m", table_height=0.1)
    assert ref.num_frames == 6 and ref.fps == 30.0
    # wrist-centred MANO moved to hand_trans, as TACO's loader does
    exp = expected_keypoints(v, pose[:, :3], np.zeros((6, 3)))
    exp = exp - exp[:, :1] + trans[:, None] - [0, 0, 0.1]
    np.testing.assert_allclose(ref.keypoints, exp, atol=1e-5)
    np.testing.assert_allclose(ref.object_pos, poses[:, :3, 3] - [0, 0, 0.1], atol=1e-6)


def _taco_hand_file(tmp_path, frames):
    trip, seq, *_ = write_taco(tmp_path)
    with open(tmp_path / "Hand_Poses" / trip / seq / "right_hand.pkl", "wb") as f:
        pickle.dump(frames, f)
    return trip, seq


def test_taco_hand_layouts_read_alike(tmp_path):
    """A dict of frames keyed by digit strings (sorted as numbers), a list of frames and one dict of
    (T, 48) / (T, 3) arrays give the same poses, in time order."""
    rng = np.random.default_rng(4)
    pose, trans = rng.normal(size=(12, 48)), rng.normal(size=(12, 3))
    layouts = {"ids": {str(i): {"hand_pose": pose[i], "hand_trans": trans[i][None]} for i in range(12)},
               "list": [{"hand_pose": list(pose[i]), "hand_trans": trans[i]} for i in range(12)],
               "arrays": {"hand_pose": pose, "hand_trans": trans}}
    for name, frames in layouts.items():
        trip, seq = _taco_hand_file(tmp_path / name, frames)
        p, t, b = read_taco_hand(tmp_path / name, trip, seq)
        np.testing.assert_array_equal(p, pose, err_msg=name)
        np.testing.assert_array_equal(t, trans, err_msg=name)
        assert b.shape == (10,)


@pytest.mark.parametrize("frames,problem", [
    ({0: {"pose": np.zeros(48), "trans": np.zeros(3)}}, r"frame 0 must be a dict with 'hand_pose' \(48\) and 'hand_trans' \(3\), got \['pose', 'trans'\]"),
    ({"hand_pose": np.zeros((5, 48)), "hand_trans": np.zeros((4, 3))}, r"5 hand_pose frames but 4 hand_trans frames"),
    ({0: {"hand_pose": np.zeros(45), "hand_trans": np.zeros(3)}}, r"frame 0 hand_pose has shape \(45,\), expected 48 values"),
    ([np.zeros(48)], r"frame 0 must be a dict"),
    ("not frames", r"expected a dict or list of frames, got str"),
])
def test_taco_bad_hand_layout_names_the_file(tmp_path, frames, problem):
    trip, seq = _taco_hand_file(tmp_path, frames)
    with pytest.raises(ReferenceError, match=r"right_hand\.pkl: " + problem):
        read_taco_hand(tmp_path, trip, seq)


@pytest.mark.parametrize("size,scale", [((10.0, 4.0, 2.0), 0.01), ((0.18, 0.05, 0.05), 1.0), ((900.0, 60.0, 20.0), 0.001)])
def test_taco_mesh_unit_is_checked(tmp_path, size, scale):
    """A '_cm' mesh is scaled by 0.01 only when that gives a hand-held size; a metre-scale one
    stays (it used to become 1.8 mm), a millimetre one is scaled by 0.001."""
    trip, seq, poses, *_ = write_taco(tmp_path)
    trimesh.creation.box(size).export(tmp_path / "Object_Models" / "081_cm.obj")
    _, _, mesh_path, _ = read_taco_object(tmp_path, trip, seq, mesh_dir=tmp_path / "meshes")
    np.testing.assert_allclose(trimesh.load(mesh_path).extents, np.array(size) * scale, rtol=1e-6)
    assert mesh_unit_scale(max(size), tmp_path) == scale


def test_taco_mesh_of_no_unit_and_flattened_poses(tmp_path):
    trip, seq, poses, *_ = write_taco(tmp_path)
    np.save(tmp_path / "Object_Poses" / trip / seq / "tool_081.npy", poses.reshape(len(poses), 16))
    pos, *_ = read_taco_object(tmp_path, trip, seq, mesh_dir=tmp_path / "meshes")
    np.testing.assert_allclose(pos, poses[:, :3, 3])
    trimesh.creation.box((5000.0, 100.0, 100.0)).export(tmp_path / "Object_Models" / "081_cm.obj")
    with pytest.raises(ReferenceError, match=r"081_cm\.obj: largest side 5000 \(file units\) is no hand-held object"):
        read_taco_object(tmp_path, trip, seq, mesh_dir=tmp_path / "meshes")
