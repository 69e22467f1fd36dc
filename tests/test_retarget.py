"""AnyTeleop position retargeting with dex-retargeting onto both bundled hands: fingertip error
against a synthetic reference below stated bounds, the Inspire's mimic joints following their
drivers, the robot-reference file round trip and its refusals, a hand that cannot be retargeted."""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest

pytest.importorskip("dex_retargeting")
pin = pytest.importorskip("pinocchio")

from dexplore.assets import HandSpecError, load_hand  # noqa: E402
from dexplore.assets.hand_urdf import keypoint_link, write_urdf_view  # noqa: E402
from dexplore.baselines.retarget import Retargeter  # noqa: E402
from dexplore.data.corpus import default_corpus_path, load_corpus  # noqa: E402
from dexplore.data.processing import resample, trim  # noqa: E402
from dexplore.data.robot_reference import (RobotReferenceError, load_robot_reference,  # noqa: E402
                                           save_robot_reference)

FRAMES = 6
# Fingertip error bounds [m], mean over the frames and tips of the first frames of mug_000 of the
# bundled corpus (measured 2026-12-20: Inspire 1.3 cm, Allegro 1.7 cm over 40 frames; the hands are
# not the human's size) and, for targets the robot can reach exactly, 5 mm (measured 3 mm: the
# optimizer's pull toward the previous frame's solution, normal_delta, keeps it a little off).
CORPUS_BOUND = {"inspire": 0.025, "allegro": 0.03}
REACHABLE_BOUND = 0.005


@pytest.fixture(scope="module")
def human():
    ref = load_corpus(default_corpus_path()).references[0]
    return trim(resample(ref, 30.0), 0, FRAMES)


@pytest.fixture(scope="module", params=["inspire", "allegro"])
def retargeted(request, human):
    spec = load_hand(request.param)
    r = Retargeter(spec, request.param)
    return request.param, spec, r, r.retarget(human)


def test_fingertip_error_on_a_corpus_reference(retargeted, human):
    hand, spec, _, robot = retargeted
    assert robot.num_frames == FRAMES and robot.joint_names == spec.finger_joints
    tips = [robot.keypoint_names.index(t.name) for t in spec.fingertips]
    human_tips = human.keypoints[:, [t.mano_index for t in spec.fingertips]]
    err = np.linalg.norm(robot.keypoints[:, tips] - human_tips, axis=-1)
    np.testing.assert_allclose(robot.fingertip_error, err, atol=1e-6)
    assert err.mean() < CORPUS_BOUND[hand], err.mean(0)
    np.testing.assert_array_equal(robot.object_pos, human.object_pos)


def test_reachable_targets_are_met(retargeted, human):
    """A synthetic reference whose mapped keypoints are a robot pose's own keypoints: the optimizer
    finds them again."""
    hand, spec, r, robot = retargeted
    kp = np.array(human.keypoints)
    for i, name in enumerate(robot.keypoint_names):
        k = next(k for k in spec.keypoints if k.name == name)
        if k.mano_index:
            kp[:, k.mano_index] = robot.keypoints[:, i]
    again = r.retarget(human.replace(keypoints=kp, name="reachable"))
    assert np.nanmean(again.fingertip_error) < REACHABLE_BOUND, again.fingertip_error


def test_saved_joint_angles_reproduce_the_keypoints(retargeted, tmp_path):
    """Forward kinematics of the saved root pose and joint angles (mimic joints as saved) through the
    URDF view land on the saved keypoints: the file is a consistent robot state."""
    from scipy.spatial.transform import Rotation

    hand, spec, _, robot = retargeted
    model = pin.buildModelFromUrdf(str(write_urdf_view(spec, tmp_path / "v.urdf")))
    data = model.createData()
    for f in range(robot.num_frames):
        q = np.zeros(model.nq)
        for i in range(1, model.njoints):
            q[model.idx_qs[i]] = robot.joint_q[f, robot.joint_names.index(model.names[i])]
        pin.framesForwardKinematics(model, data, q)
        rot, pos = Rotation.from_quat(robot.root_pose[f, 3:]).as_matrix(), robot.root_pose[f, :3]
        for i, k in enumerate(spec.tracked_keypoints):
            local = (np.asarray(k.offset) if k.mano_index == 0 else
                     data.oMf[model.getFrameId(keypoint_link(spec, k.name))].translation)
            np.testing.assert_allclose(pos + rot @ local, robot.keypoints[f, i], atol=2e-5)


def test_inspire_mimic_joints_follow_their_drivers(retargeted):
    hand, spec, _, robot = retargeted
    if hand != "inspire":
        pytest.skip("the Allegro has no mimic joints")
    assert len(spec.mimic_joints) == 6
    q = robot.joint_q
    moved = 0
    for m in spec.mimic_joints:
        drv, mim = q[:, robot.joint_names.index(m.driver)], q[:, robot.joint_names.index(m.joint)]
        np.testing.assert_allclose(mim, m.multiplier * drv + m.offset, atol=1e-6)
        moved += np.ptp(drv) > 1e-3 or abs(drv).max() > 1e-3
    assert moved >= 3  # the drivers do move, so the check is not on a hand at rest


def test_round_trip_and_refusals(retargeted, tmp_path):
    hand, spec, _, robot = retargeted
    path = save_robot_reference(robot, tmp_path / "r.npz")
    back = load_robot_reference(path)
    for key in ("root_pose", "joint_q", "keypoints", "object_pos", "object_quat", "human_fingertips", "fingertip_error",
                "penetration"):
        np.testing.assert_array_equal(getattr(back, key), getattr(robot, key), err_msg=key)
    for key in ("name", "hand", "fps", "joint_names", "keypoint_names", "fingertip_names", "mimic", "object_id",
                "source", "meta"):
        assert getattr(back, key) == getattr(robot, key), key
    fields = dict(np.load(path, allow_pickle=False))
    bad = tmp_path / "bad.npz"
    np.savez(bad, **{**fields, "joint_q": fields["joint_q"][:, :-1]})
    with pytest.raises(RobotReferenceError, match=r"bad\.npz: joint_q: must have shape \(T, \d+\)"):
        load_robot_reference(bad)
    np.savez(bad, **{k: v for k, v in fields.items() if k != "root_pose"})
    with pytest.raises(RobotReferenceError, match=r"bad\.npz: missing keys \['root_pose'\]"):
        load_robot_reference(bad)
    if spec.mimic_joints:
        q = fields["joint_q"].copy()
        q[2, robot.joint_names.index(spec.mimic_joints[0].joint)] += 0.01
        np.savez(bad, **{**fields, "joint_q": q})
        with pytest.raises(RobotReferenceError, match=r"bad\.npz: joint_q: mimic joint .* at frame 2"):
            load_robot_reference(bad)


def test_cli_writes_references_and_refuses_an_unretargetable_hand(tmp_path, capsys):
    from dexplore.cli.retarget import main

    out = tmp_path / "out"
    assert main(["--hand", "inspire", "--out", str(out), "--max-sequences", "1", "--max-frames", "3"]) == 0
    (only,) = sorted(out.glob("*.npz"))
    assert load_robot_reference(only).num_frames == 3 and (out / "quality.json").is_file()
    src = load_hand("inspire").spec_path
    text = src.read_text()
    start = text.index("[[keypoints]]\nname = \"thumb_tip\"")
    spec = tmp_path / "wrist_only.toml"
    spec.write_text(text[:start].replace('model = "inspire_right.xml"', f'model = "{src.parent / "inspire_right.xml"}"')
                    .replace('fingertips = ["thumb_tip", "index_tip", "middle_tip", "ring_tip", "pinky_tip"]',
                             'fingertips = ["wrist"]'))
    capsys.readouterr()
    assert main(["--hand", str(spec), "--out", str(tmp_path / "o2")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "wrist_only.toml" in err[0] and "cannot be retargeted" in err[0], err
    # a split the corpus lacks (the bundled one has no unseen objects): one line, --out untouched
    assert main(["--hand", "inspire", "--out", str(tmp_path / "o3"), "--split", "unseen_objects"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no 'unseen_objects' sequences to retarget" in err[0], err
    assert not (tmp_path / "o3").exists()


def test_one_retargeter_retargets_sequence_after_sequence(retargeted, human):
    """Every sequence gets a fresh optimizer: the third retargeting of the same reference by one
    Retargeter is the first's (dex-retargeting's build() would otherwise pile up its dummy joints)."""
    _, _, r, robot = retargeted
    r.retarget(human)
    third = r.retarget(human)
    np.testing.assert_array_equal(third.joint_q, robot.joint_q)
    np.testing.assert_array_equal(third.root_pose, robot.root_pose)


def test_object_penetration_of_a_family_object():
    """A family object is found by name (it was taken for a mesh path and failed to load):
    a point at its centroid is inside by the half-width, one beside it is not."""
    from dexplore.baselines.retarget import object_penetration

    pts = np.array([[[0.0, 0.0, 0.0]], [[0.5, 0.0, 0.0]]])   # (T=2, P=1, 3), object at the origin
    pose_q = np.tile([0.0, 0.0, 0.0, 1.0], (2, 1))
    depth = object_penetration(pts, np.zeros((2, 3)), pose_q, "box_060x060x060", source="/nowhere/ref.npz")
    assert depth[1] == 0.0 and depth[0] == pytest.approx(0.03, abs=1e-6)
