"""The robot-reference reader's archive refusals (the shared ``read_npz_fields``, which the
human-reference reader also uses: tests/test_reference_fields.py): unknown keys, object arrays
and a truncated file, each one line naming the file."""

from __future__ import annotations

import numpy as np
import pytest

from dexplore.data.robot_reference import (RobotReference, RobotReferenceError, load_robot_reference,
                                           save_robot_reference)


def _robot(T: int = 3) -> RobotReference:
    pose = np.tile(np.array([0, 0, 0.1, 0, 0, 0, 1], np.float32), (T, 1))
    return RobotReference(
        name="tiny", hand="allegro", fps=30.0, joint_names=("j0", "j1"), keypoint_names=("wrist", "tip"),
        fingertip_names=("tip",), mimic=(), root_pose=pose, joint_q=np.zeros((T, 2)),
        keypoints=np.zeros((T, 2, 3)), object_pos=np.zeros((T, 3)), object_quat=np.tile([0, 0, 0, 1.0], (T, 1)),
        object_id="cube", human_fingertips=np.full((T, 1, 3), np.nan), fingertip_error=np.full((T, 1), np.nan),
        penetration=np.zeros(T))


@pytest.fixture
def fields(tmp_path):
    path = save_robot_reference(_robot(), tmp_path / "r.npz")
    assert load_robot_reference(path).num_frames == 3
    return dict(np.load(path, allow_pickle=False))


def test_unknown_key(fields, tmp_path):
    bad = tmp_path / "bad.npz"
    np.savez(bad, **fields, extra=np.zeros(3))
    with pytest.raises(RobotReferenceError, match=r"^\S*bad\.npz: unknown keys \['extra'\]$"):
        load_robot_reference(bad)


def test_object_array(fields, tmp_path):
    bad = tmp_path / "bad.npz"
    np.savez(bad, **{**fields, "penetration": fields["penetration"].astype(object)})
    with pytest.raises(RobotReferenceError, match=r"bad\.npz: penetration: an object array \(readable only by unpickling\)"):
        load_robot_reference(bad)


def test_truncated_file(tmp_path):
    good = save_robot_reference(_robot(), tmp_path / "good.npz")
    cut = tmp_path / "cut.npz"
    cut.write_bytes(good.read_bytes()[:200])
    with pytest.raises(RobotReferenceError, match=r"cut\.npz: cannot read the file \(truncated or corrupt\?\)"):
        load_robot_reference(cut)


def test_bare_npy_array_is_refused_by_both_readers(tmp_path):
    from dexplore.data.reference import ReferenceError, load_reference

    bare = tmp_path / "bare.npz"
    with open(bare, "wb") as f:
        np.save(f, np.zeros(3, np.float32))
    with pytest.raises(RobotReferenceError, match=r"bare\.npz: not an \.npz archive of robot-reference keys$"):
        load_robot_reference(bare)
    with pytest.raises(ReferenceError,
                       match=r"bare\.npz: not an \.npz archive of reference keys \(a single float32 array\)$"):
        load_reference(bare)
