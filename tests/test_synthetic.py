"""Synthetic corpus: hand model FK, grasp synthesis, sequence properties, determinism, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dexplore.data import load_corpus, quality_report, resolve_object_mesh
from dexplore.data.rotations import quat_conj, quat_mul, quat_rotate
from dexplore.data.synthetic import (
    PHASES,
    RIGHT_HAND,
    GraspCandidate,
    MocapNoise,
    apply_noise,
    close_hand,
    generate_object_sequences,
    hand_fk,
)
from dexplore.data.synthetic.__main__ import main as corpus_main
from dexplore.data.synthetic.grasp import _score
from dexplore.data.synthetic.grasp_quality import grasp_quality
from dexplore.data.synthetic.hand_model import FINGER_JOINTS, FINGERS, KEYPOINT_FROM_JOINT, MANO_PARENTS

OBJECT = "sphere"


@pytest.fixture(scope="module")
def sphere_refs():
    return generate_object_sequences(OBJECT, 2, seed=5, tries=4)


def _bone_lengths(kp):
    pairs = [(0, 1), (1, 2), (2, 3), (3, 4)] + [(0, b) for b in (5, 9, 13, 17)]
    pairs += [(b + i, b + i + 1) for b in (5, 9, 13, 17) for i in range(3)]
    return np.stack([np.linalg.norm(kp[..., a, :] - kp[..., b, :], axis=-1) for a, b in pairs], -1)


def test_fk_rest_pose_is_the_mano_template():
    kp = hand_fk(RIGHT_HAND, np.zeros(3), np.tile([0, 0, 0, 1.0], (16, 1)))
    for k, j in enumerate(KEYPOINT_FROM_JOINT):
        if j >= 0:
            np.testing.assert_allclose(kp[k], RIGHT_HAND.rest_joints[j], atol=1e-12)
    # FACTS.md 4.4 bone lengths (mm): index wrist->1 90.6, 1->2 33.0, 2->3 22.2
    assert np.linalg.norm(kp[5]) * 1e3 == pytest.approx(90.6, abs=0.1)
    assert np.linalg.norm(kp[6] - kp[5]) * 1e3 == pytest.approx(33.0, abs=0.1)
    assert np.linalg.norm(kp[7] - kp[6]) * 1e3 == pytest.approx(22.2, abs=0.1)


def test_fk_single_joint_against_scipy_and_rigid_bones():
    params = np.zeros((5, 4))
    params[1, 2] = 0.9  # index PIP only
    rot = RIGHT_HAND.local_rotations(params)
    kp = hand_fk(RIGHT_HAND, np.zeros(3), rot)
    rest = hand_fk(RIGHT_HAND, np.zeros(3), np.tile([0, 0, 0, 1.0], (16, 1)))
    r = Rotation.from_rotvec(0.9 * RIGHT_HAND.flex_axes[1])
    for k in (7, 8):  # DIP and tip turn about the PIP (keypoint 6)
        np.testing.assert_allclose(kp[k], rest[6] + r.apply(rest[k] - rest[6]), atol=1e-12)
    np.testing.assert_allclose(kp[:7], rest[:7], atol=1e-12)
    # flexion bends toward the palm (-y in the hand frame)
    assert kp[8, 1] < rest[8, 1] - 0.01
    # random poses + wrist: bones keep their lengths, and the wrist rotation is rigid
    rng = np.random.default_rng(0)
    p = rng.uniform(0, 1.2, size=(6, 5, 4))
    rot = RIGHT_HAND.local_rotations(p)
    q = Rotation.random(6, random_state=1).as_quat()
    rot[:, 0] = q
    w = rng.normal(size=(6, 3))
    kp = hand_fk(RIGHT_HAND, w, rot)
    np.testing.assert_allclose(_bone_lengths(kp), np.tile(_bone_lengths(rest), (6, 1)), atol=1e-9)
    rot0 = rot.copy()
    rot0[:, 0] = [0, 0, 0, 1.0]
    np.testing.assert_allclose(kp, w[:, None] + quat_rotate(q[:, None], hand_fk(RIGHT_HAND, np.zeros(3), rot0)), atol=1e-12)


def test_grasp_tips_on_surface_without_penetration():
    mesh = resolve_object_mesh(OBJECT)
    rest_height = -mesh.bounds[0, 2]
    g = close_hand(mesh, rest_height, GraspCandidate("top", 0.3, (0.0, 0.0, 0.0), 0.9, 1.3, 0.08))
    assert g is not None and g.contact[0] and g.contact.sum() >= 3
    assert np.all(np.abs(g.tip_distance[g.contact]) < 0.003)
    rot = RIGHT_HAND.local_rotations(g.params)
    rot[0] = g.wrist_quat
    kp = hand_fk(RIGHT_HAND, g.wrist_pos, rot)
    import trimesh

    depth = trimesh.proximity.signed_distance(mesh, kp)  # > 0 inside
    assert depth.max() < 0.001
    assert kp[:, 2].min() > -rest_height  # above the table


def test_sequence_properties(sphere_refs):
    mesh = resolve_object_mesh(OBJECT)
    rest_height = -mesh.bounds[0, 2]
    for ref in sphere_refs:
        assert ref.fps == 30.0 and 3.0 <= ref.duration <= 6.0
        # rotations reproduce the stored keypoints through the model's FK
        np.testing.assert_allclose(hand_fk(RIGHT_HAND, ref.keypoints[:, 0], ref.joint_rotations), ref.keypoints, atol=2e-6)
        # starts and ends at rest, upright (yaw only), on the table
        for f in (0, -1):
            assert ref.object_pos[f, 2] == pytest.approx(rest_height, abs=1e-6)
            q = ref.object_quat[f]
            assert abs(q[0]) < 1e-6 and abs(q[1]) < 1e-6
        ph = ref.meta["phases"]
        assert list(ph) == list(PHASES)
        g0, g1 = ph["close"][0], ph["release"][1]
        # the hand starts 15-25 cm from where it grasps (+ 4 cm up)
        d = np.linalg.norm(ref.keypoints[0, 0] - ref.keypoints[g0, 0])
        assert 0.15 <= d <= np.hypot(0.25, 0.04) + 1e-6
        # rigid attachment: the wrist pose in the object frame stays fixed while grasped
        rel_p = quat_rotate(quat_conj(ref.object_quat[g0:g1]), ref.keypoints[g0:g1, 0] - ref.object_pos[g0:g1])
        rel_q = quat_mul(quat_conj(ref.object_quat[g0:g1]), ref.joint_rotations[g0:g1, 0])
        np.testing.assert_allclose(rel_p, np.tile(rel_p[0], (g1 - g0, 1)), atol=1e-5)
        np.testing.assert_allclose(np.abs(np.sum(rel_q * rel_q[0], -1)), 1.0, atol=1e-5)
        assert ref.object_pos[:, 2].max() > rest_height + 0.07  # it was lifted
        assert ref.keypoints[..., 2].min() > 0.0
        rep = quality_report(ref, mesh)
        assert rep.max_penetration < 0.002
        assert rep.no_contact_motion == 0.0 and rep.moving_fraction > 0.2
        assert rep.passes()


def test_noise_degrades_quality(sphere_refs):
    ref = sphere_refs[0]
    mesh = resolve_object_mesh(OBJECT)
    noisy = apply_noise(ref, MocapNoise(jitter=0.003, time_offset=4), np.random.default_rng(0))
    assert quality_report(noisy, mesh).jitter > 5 * quality_report(ref, mesh).jitter
    np.testing.assert_array_equal(noisy.object_pos[10], ref.object_pos[6])
    assert noisy.meta["noise"]["time_offset"] == 4


def test_cli_writes_a_deterministic_corpus(tmp_path, sphere_refs, capsys):
    out = corpus_main(["--out", str(tmp_path / "c"), "--per-object", "2", "--seed", "5", "--objects", OBJECT, "--tries", "4"])
    index = json.loads((out / "index.json").read_text())
    assert index["seed"] == 5 and index["generator_version"] == 2 and len(index["sequences"]) == 2
    assert sorted(r["split"] for r in index["sequences"]) == ["test", "train"]
    corpus = load_corpus(out)
    # same seed -> same data as the fixture generated in-process
    for a, b in zip(corpus.references, sphere_refs):
        assert a.name == b.name
        np.testing.assert_array_equal(a.keypoints, b.keypoints)
        np.testing.assert_array_equal(a.object_quat, b.object_quat)
    # a second corpus into the same folder: refused in one line, the first one untouched
    before = {f.name: f.read_bytes() for f in out.iterdir()}
    capsys.readouterr()
    args = ["--out", str(out), "--per-object", "1", "--seed", "6", "--objects", OBJECT, "--tries", "4"]
    with pytest.raises(SystemExit) as exc:
        corpus_main(args)
    err = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 2 and len(err) == 1 and "already holds a corpus (3 files" in err[0] and "--overwrite" in err[0]
    assert {f.name: f.read_bytes() for f in out.iterdir()} == before
    # --overwrite: the new corpus alone, nothing of the earlier one left, no staging folder beside it
    corpus_main(args + ["--overwrite"])
    (seq,) = json.loads((out / "index.json").read_text())["sequences"]
    assert sorted(f.name for f in out.iterdir()) == sorted([seq["file"], "index.json"])
    assert sorted(f.name for f in tmp_path.iterdir()) == ["c"]
    assert json.loads((out / "index.json").read_text())["seed"] == 6 and len(load_corpus(out)) == 1


def test_grasp_quality_on_a_box_by_hand():
    import trimesh

    box = trimesh.creation.box((0.08, 0.06, 0.05))  # centre of mass at the origin
    far = [0.0, 0.0, 0.5]
    # thumb on the -y face, index on the +y face: normals -y and +y, 180 deg apart; the
    # segment between them is 6 cm long and passes through the centre of mass
    tips = np.array([[0.01, -0.03, 0.0], [0.01, 0.03, 0.0], far, far, far])
    q = grasp_quality(box, tips)
    assert q.opposition_deg == pytest.approx(180.0) and q.opposing_finger == "index" and q.contacts == 2
    assert q.pinch_width == pytest.approx(0.06) and q.com_offset == pytest.approx(0.01)
    assert q.opposes and _score(q) > 0
    # thumb on top (+z), fingers on a side (+y): 90 deg, nothing squeezes -> unusable
    tips = np.array([[0.0, 0.0, 0.025], [0.0, 0.03, 0.0], [0.01, 0.03, 0.0], far, far])
    q = grasp_quality(box, tips)
    assert q.opposition_deg == pytest.approx(90.0) and not q.opposes and _score(q) == -1.0
    # no thumb contact: no opposition at all
    q = grasp_quality(box, np.array([far, [0.0, 0.03, 0.0], far, far, [0.0, -0.03, 0.0]]))
    assert q.opposition_deg == 0.0 and q.opposing_finger == "" and q.contacts == 2


def test_synthesized_grasps_oppose(sphere_refs):
    mesh = resolve_object_mesh(OBJECT)
    from dexplore.data.synthetic.grasp_quality import reference_grasp_quality

    for ref in sphere_refs:
        meta = ref.meta["grasp_quality"]
        assert meta["opposition_deg"] > 120.0
        # recomputed from the stored keypoints (float32) at mid-lift
        q = reference_grasp_quality(ref, mesh)
        assert q.opposes and q.opposition_deg == pytest.approx(meta["opposition_deg"], abs=2.0)


def test_clearance_queries_in_chunks_give_the_same_sequences(monkeypatch, sphere_refs):
    """The grasp search queries the mesh a few approach steps / finger-closing rows at a time and
    stops at the first contact (speed): one query over every row gives the same sequences, bit
    for bit, as do chunks of one row."""
    from dexplore.data.synthetic import grasp

    for chunk in (10_000, 1):
        monkeypatch.setattr(grasp, "_EVENT_CHUNK", chunk)
        monkeypatch.setattr(grasp, "_APPROACH_CHUNK", chunk)
        for a, b in zip(generate_object_sequences(OBJECT, 2, seed=5, tries=4), sphere_refs):
            np.testing.assert_array_equal(a.keypoints, b.keypoints, err_msg=f"chunk {chunk}")
            np.testing.assert_array_equal(a.object_pos, b.object_pos, err_msg=f"chunk {chunk}")
