"""The GRAB reader on small files written in each layout GRAB's npz come in (pickled groups,
the whole dict under one key or in an .npy, flat keys without pickle), with hand_pose or
fullpose, frame-rate fields, millimetre translations, and malformed files (one line each,
naming the file and the field)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from dexplore.data import ReferenceError
from dexplore.data.loaders import load_grab, read_grab

T = 13


def grab_dict(seed=1, n_comps=6, mm=False):
    """A GRAB sequence dict as the release holds it (rhand, object, table, body, contact, ...)."""
    rng = np.random.default_rng(seed)
    s = 1000.0 if mm else 1.0
    pca = rng.normal(scale=0.3, size=(T, n_comps))
    return dict(
        gender="male", sbj_id="s1", obj_name="mug", motion_intent="lift", framerate=120.0, n_frames=T, n_comps=n_comps,
        rhand={"params": {"global_orient": rng.normal(scale=0.5, size=(T, 3)), "hand_pose": pca,
                          "transl": s * (rng.normal(scale=0.1, size=(T, 3)) + [0, 0, 0.9]),
                          "fullpose": np.pad(pca, ((0, 0), (0, 45 - n_comps)))}, "vtemp": None},
        object={"params": {"global_orient": rng.normal(size=(T, 3)), "transl": s * (rng.normal(scale=0.1, size=(T, 3)) + [0, 0, 0.8])},
                "object_mesh": "tools/object_meshes/contact_meshes/mug.ply"},
        table={"params": {"global_orient": np.zeros((T, 3)), "transl": s * np.tile([0.0, 0.0, 0.75], (T, 1))},
               "table_mesh": "tools/object_meshes/contact_meshes/table.ply"},
        body={"params": {"transl": rng.normal(size=(T, 3)), "fullpose": np.zeros((T, 165))}, "vtemp": "tools/subject_meshes/male/s1.ply"},
        contact={"body": np.zeros((T, 10475), np.int8), "object": np.zeros((T, 50), np.int8)},
    )


def save_grab(path, data):
    """GRAB's release layout: every top-level key a 0-d (object) array."""
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **{k: np.array(v, dtype=object) if isinstance(v, dict) else np.array(v) for k, v in data.items()})
    return path


def flatten(d, prefix="", sep="."):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}{sep}", sep))
        elif v is not None:
            out[f"{prefix}{k}"] = np.asarray(v)
    return out


def read_layouts(tmp_path, data):
    """The same dict in each accepted layout -> read_grab of each."""
    whole = tmp_path / "whole.npz"
    np.savez(whole, data=np.array(data, dtype=object))
    npy = tmp_path / "whole.npy"
    np.save(npy, np.array(data, dtype=object))
    dotted, slashed = tmp_path / "dotted.npz", tmp_path / "slashed.npz"
    np.savez(dotted, **flatten(data))
    np.savez(slashed, **flatten(data, sep="/"))
    files = {"release": save_grab(tmp_path / "release.npz", data), "whole": whole, "npy": npy, "dotted": dotted, "slashed": slashed}
    return {name: read_grab(f) for name, f in files.items()}


def test_every_layout_reads_the_same_sequence(tmp_path, monkeypatch):
    data = grab_dict()
    pickles = []
    real_load = np.load
    monkeypatch.setattr(np, "load", lambda f, *a, **kw: pickles.append((str(f), kw.get("allow_pickle"))) or real_load(f, *a, **kw))
    seqs = read_layouts(tmp_path, data)
    # the flat archives are read without pickle; the pickled layouts need (and get) it
    assert {f.rsplit("/", 1)[1] for f, p in pickles if p} == {"release.npz", "whole.npz", "whole.npy"}
    hp, op = data["rhand"]["params"], data["object"]["params"]
    for name, seq in seqs.items():
        assert (seq.obj_name, seq.framerate, seq.n_frames, seq.n_comps, seq.unit_scale) == ("mug", 120.0, T, 6, 1.0), name
        np.testing.assert_array_equal(seq.object_transl, op["transl"], err_msg=name)
        np.testing.assert_array_equal(seq.object_orient, op["global_orient"], err_msg=name)
        np.testing.assert_array_equal(seq.table_transl[:, 2], 0.75, err_msg=name)
        hand = seq.hands["right"]
        np.testing.assert_array_equal(hand["hand_pose"], hp["hand_pose"], err_msg=name)
        assert hand["num_pca_comps"] == 6 and set(seq.hands) == {"right"}, name
        assert seq.object_mesh.endswith("mug.ply") and seq.table_mesh.endswith("table.ply"), name


def test_hand_pose_fields(tmp_path):
    """PCA hand_pose with n_comps; without n_comps its width; (T, 45) hand_pose is axis-angle;
    fullpose (T, 45) or (T, 48, global orientation first) when hand_pose is absent or does not
    fit n_comps."""
    data = grab_dict()
    hp = data["rhand"]["params"]
    cases = {
        "no_n_comps": ({k: v for k, v in data.items() if k != "n_comps"}, hp["hand_pose"], 6),
        "axis_angle": (dict(data, rhand={"params": dict(hp, hand_pose=hp["fullpose"])}), hp["fullpose"], None),
        "fullpose_only": (dict(data, rhand={"params": {k: v for k, v in hp.items() if k != "hand_pose"}}), hp["fullpose"], None),
        "pca_mismatch": (dict(data, n_comps=24), hp["fullpose"], None),
    }
    for name, (d, pose, comps) in cases.items():
        seq = read_grab(save_grab(tmp_path / f"{name}.npz", d))
        np.testing.assert_array_equal(seq.hands["right"]["hand_pose"], pose, err_msg=name)
        assert seq.hands["right"]["num_pca_comps"] == comps, name
    full48 = {"transl": hp["transl"], "fullpose": np.concatenate([hp["global_orient"], hp["fullpose"]], axis=1)}
    seq = read_grab(save_grab(tmp_path / "full48.npz", dict(data, rhand={"params": full48})))
    np.testing.assert_array_equal(seq.hands["right"]["global_orient"], hp["global_orient"])
    np.testing.assert_array_equal(seq.hands["right"]["hand_pose"], hp["fullpose"])


def test_frame_rate_fields_and_aliases(tmp_path):
    data = grab_dict()
    base = {k: v for k, v in data.items() if k != "framerate"}
    assert read_grab(save_grab(tmp_path / "fps.npz", dict(base, fps=60))).framerate == 60.0
    assert read_grab(save_grab(tmp_path / "mocap.npz", dict(base, mocap_framerate=np.float32(100.0)))).framerate == 100.0
    with pytest.raises(ReferenceError, match=r"none\.npz: GRAB file has no frame rate .*pass source_fps="):
        read_grab(save_grab(tmp_path / "none.npz", base))
    assert read_grab(tmp_path / "none.npz", source_fps=120).framerate == 120.0
    # 'trans' for 'transl'; no n_frames (taken from the arrays); no obj_name (from the mesh name)
    op = data["object"]["params"]
    lean = {k: v for k, v in data.items() if k not in ("n_frames", "obj_name")}
    lean["object"] = {"params": {"global_orient": op["global_orient"], "trans": op["transl"]}, "object_mesh": "x/camera.ply"}
    seq = read_grab(save_grab(tmp_path / "lean.npz", lean))
    assert (seq.n_frames, seq.obj_name) == (T, "camera")
    np.testing.assert_array_equal(seq.object_transl, op["transl"])


def test_millimetre_translations_are_detected(tmp_path):
    m = read_grab(save_grab(tmp_path / "m.npz", grab_dict()))
    mm = read_grab(save_grab(tmp_path / "mm.npz", grab_dict(mm=True)))
    assert (m.unit_scale, mm.unit_scale) == (1.0, 0.001)
    np.testing.assert_allclose(mm.object_transl, m.object_transl, atol=1e-12)
    np.testing.assert_allclose(mm.table_transl, m.table_transl, atol=1e-12)
    np.testing.assert_allclose(mm.hands["right"]["transl"], m.hands["right"]["transl"], atol=1e-12)
    np.testing.assert_array_equal(mm.object_orient, m.object_orient)  # angles keep their unit
    assert read_grab(tmp_path / "mm.npz", unit="mm").unit_scale == 0.001
    assert read_grab(tmp_path / "m.npz", unit="mm").object_transl[0, 2] < 0.01  # a forced unit is obeyed
    d = grab_dict()
    d["object"]["params"]["transl"] = d["object"]["params"]["transl"] * 20.0  # about 16 units up: no unit fits
    with pytest.raises(ReferenceError, match=r"odd\.npz: translations reach [\d.]+ \(file units\), neither metres"):
        read_grab(save_grab(tmp_path / "odd.npz", d))
    with pytest.raises(ReferenceError, match=r"m\.npz: unit must be 'auto', 'm' or 'mm', got 'cm'"):
        read_grab(tmp_path / "m.npz", unit="cm")


def _broken(data, path, *value):
    """``data`` with the field at ``path`` (keys) set to ``value`` (none: removed)."""
    node = data
    for k in path[:-1]:
        node = node[k]
    if value:
        node[path[-1]] = value[0]
    else:
        del node[path[-1]]
    return data


@pytest.mark.parametrize("path, value, problem", [
    (("object",), (), r"GRAB file lacks key 'object'"),
    (("object", "params", "global_orient"), (), r"GRAB group 'object' lacks params 'global_orient'"),
    (("object", "params", "transl"), (np.zeros((T - 1, 3)),), r"object\.params\.transl has shape \(12, 3\), expected \(13, 3\)"),
    (("object",), ("a string",), r"GRAB group 'object' is a str, expected a dict of params"),
    (("rhand", "params", "transl"), (), r"GRAB group 'rhand' lacks params 'transl'"),
    (("rhand", "params", "global_orient"), (np.zeros((T, 4)),), r"rhand\.params\.global_orient has shape \(13, 4\), expected \(13, 3\)"),
    (("rhand", "params", "hand_pose"), (np.full((T, 6), np.nan),), r"rhand\.params\.hand_pose holds NaN/Inf"),
    (("rhand", "params", "fullpose"), (np.zeros((T, 30)),), r"rhand\.params\.fullpose has shape \(13, 30\), expected \(13, 45 or 48\)"),
    (("rhand", "params", "transl"), (np.array(["a"] * T),), r"rhand\.params\.transl is not numeric"),
    (("framerate",), ("fast",), r"framerate must be one number, got 'fast'"),
    (("framerate",), (-120.0,), r"framerate must be > 0"),
    (("n_frames",), (0,), r"n_frames must be > 0"),
    (("table", "params"), (np.zeros(3),), r"table\.params is a ndarray, expected a dict"),
])
def test_malformed_fields_fail_in_one_line_naming_file_and_field(tmp_path, path, value, problem):
    f = save_grab(tmp_path / "bad_seq.npz", _broken(grab_dict(), path, *value))
    with pytest.raises(ReferenceError, match=r"bad_seq\.npz: " + problem) as info:
        read_grab(f)
    assert len(str(info.value).splitlines()) == 1


def test_hand_pose_that_fits_nothing_and_broken_archives(tmp_path):
    d = grab_dict()
    d["n_comps"] = 24
    del d["rhand"]["params"]["fullpose"]
    with pytest.raises(ReferenceError, match=r"rhand\.params\.hand_pose holds 6 PCA values per frame but n_comps is 24"):
        read_grab(save_grab(tmp_path / "pca.npz", d))
    del d["rhand"]["params"]["hand_pose"]
    with pytest.raises(ReferenceError, match=r"rhand\.params has neither 'hand_pose' nor 'fullpose'"):
        read_grab(save_grab(tmp_path / "nopose.npz", d))
    clash = tmp_path / "clash.npz"
    np.savez(clash, **{"object": np.zeros(3), "object.params.transl": np.zeros((T, 3))})
    with pytest.raises(ReferenceError, match=r"clash\.npz: GRAB key 'object\.params\.transl' nests under 'object', which is a value"):
        read_grab(clash)
    (tmp_path / "cut.npz").write_bytes(save_grab(tmp_path / "ok.npz", grab_dict()).read_bytes()[:300])
    with pytest.raises(ReferenceError, match=r"cut\.npz: cannot read GRAB file"):
        read_grab(tmp_path / "cut.npz")
    with pytest.raises(ReferenceError, match=r"absent\.npz: no such file"):
        read_grab(tmp_path / "absent.npz")


def test_fullpose_and_millimetres_give_the_same_keypoints_through_mano(tmp_path):
    """Through a stand-in MANO (tests/test_loaders.py, hand components = identity): PCA
    hand_pose in metres, and fullpose (the PCA values padded to 45) in millimetres, give the
    same keypoints; meshes in millimetres are refused by name."""
    pytest.importorskip("smplx")
    from test_loaders import fake_mano

    fake_mano(tmp_path / "mano")
    root = tmp_path / "grab_root"
    mesh_dir = root / "tools" / "object_meshes" / "contact_meshes"
    mesh_dir.mkdir(parents=True)
    trimesh.creation.box((0.05, 0.05, 0.08)).export(mesh_dir / "mug.ply")
    trimesh.creation.box((1.0, 0.8, 0.75)).apply_translation([0, 0, 0.375]).export(mesh_dir / "table.ply")
    pca = save_grab(root / "grab" / "s1" / "mug_lift_1.npz", grab_dict())
    mm = grab_dict(mm=True)
    del mm["rhand"]["params"]["hand_pose"]
    full = save_grab(root / "grab" / "s1" / "mug_lift_2.npz", mm)
    flat = grab_dict()
    flat["rhand"]["params"]["hand_pose"] = np.zeros((T, 6))
    flat = save_grab(root / "grab" / "s1" / "mug_lift_0.npz", flat)
    a, b, c = (load_grab(f, mano_model_dir=tmp_path / "mano") for f in (pca, full, flat))
    assert a.meta["hand_pose"] == "pca" and b.meta["hand_pose"] == "axis-angle" and b.meta["unit_scale"] == 0.001
    assert a.meta["table_top"] == pytest.approx(1.5)  # posed table mesh top: 0.75 + 0.75
    assert np.abs(a.keypoints - c.keypoints).max() > 1e-3  # the finger pose reaches the joints
    np.testing.assert_allclose(b.keypoints, a.keypoints, atol=1e-5)
    np.testing.assert_allclose(b.object_pos, a.object_pos, atol=1e-9)
    trimesh.creation.box((50.0, 50.0, 80.0)).export(mesh_dir / "mug.ply")
    with pytest.raises(ReferenceError, match=r"mug_lift_1\.npz: the object mesh .*mug\.ply is 80 across, outside \[0\.005, 2\.0\] m "
                                             r"\(millimetres\? GRAB meshes are in metres\)"):
        load_grab(pca, mano_model_dir=tmp_path / "mano")
    trimesh.creation.box((0.05, 0.05, 0.08)).export(mesh_dir / "mug.ply")
    vt = root / "tools" / "subject_meshes" / "male" / "s1_rhand.ply"
    vt.parent.mkdir(parents=True)
    trimesh.Trimesh(np.random.default_rng(0).normal(scale=60.0, size=(778, 3)), [[0, 1, 2]], process=False).export(vt)
    d = grab_dict()
    d["rhand"]["vtemp"] = "tools/subject_meshes/male/s1_rhand.ply"
    with pytest.raises(ReferenceError, match=r"the subject hand template .*s1_rhand\.ply is [\d.]+ across.*millimetres\?"):
        load_grab(save_grab(root / "grab" / "s1" / "mug_lift_3.npz", d), mano_model_dir=tmp_path / "mano")
