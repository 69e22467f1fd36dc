"""Eval metrics against a hand-made rollout whose errors are known by construction."""

import numpy as np
import pytest

from dexplore.eval.metrics import (
    SuccessCriteria,
    aggregate,
    frame_errors,
    quat_angle,
    sequence_result,
)


def _quat_z(angle):
    return np.stack([np.zeros_like(angle), np.zeros_like(angle), np.sin(angle / 2), np.cos(angle / 2)], -1)


def _rollout(T, dz, dtheta, dtip):
    """Reference at rest; the rollout offsets the object by dz [m] in z, rotates it by
    dtheta [rad] about z and shifts each of 5 fingertips by dtip [m] in x."""
    ref_pos = np.zeros((T, 3))
    ref_rot = _quat_z(np.zeros(T))
    ref_tips = np.random.default_rng(0).normal(size=(T, 5, 3))
    pos = ref_pos + np.array([0, 0, 1.0]) * np.asarray(dz)[:, None]
    rot = _quat_z(np.asarray(dtheta, float))
    tips = ref_tips + np.array([1.0, 0, 0]) * np.asarray(dtip)[:, None, None]
    return frame_errors(pos, rot, ref_pos, ref_rot, tips, ref_tips)


def test_known_errors_and_success():
    T = 10
    e = _rollout(T, np.full(T, 0.03), np.full(T, 0.4), np.full(T, 0.05))
    np.testing.assert_allclose(e.translation, 0.03, atol=1e-12)
    np.testing.assert_allclose(e.rotation, 0.4, atol=1e-9)
    np.testing.assert_allclose(e.finger, 0.05, atol=1e-12)
    r = sequence_result("a", e, T, SuccessCriteria())
    assert r.success and r.frames_played == T and r.ended_by == ""
    assert r.translation_err == pytest.approx(0.03)


def test_failure_cuts_at_first_violation():
    T = 10
    dz = np.full(T, 0.02)
    dz[6:] = 0.5  # object dropped away from the reference at frame 6
    e = _rollout(T, dz, np.zeros(T), np.zeros(T))
    r = sequence_result("b", e, T, SuccessCriteria())
    assert not r.success and r.frames_played == 7 and r.ended_by == "object_position"
    # mean over frames 0..6: six frames at 2 cm and one at 50 cm
    assert r.translation_err == pytest.approx((6 * 0.02 + 0.5) / 7)


def test_short_or_diverged_rollout_fails():
    e = _rollout(5, np.zeros(5), np.zeros(5), np.zeros(5))
    short, blown = sequence_result("c", e, 8, SuccessCriteria()), sequence_result("d", e, 5, SuccessCriteria(), diverged=True)
    assert not short.success and short.ended_by == "short"
    assert not blown.success and blown.ended_by == "diverged"


def test_ended_by_names_every_limit_of_the_first_violating_frame():
    T = 8
    dtheta, dtip, dz = np.zeros(T), np.zeros(T), np.zeros(T)
    dtheta[3:] = 1.5  # rotation beyond 1.2 rad from frame 3
    dtip[3:] = 0.2  # fingertips 20 cm off from frame 3 too
    dz[5:] = 0.5  # the object position only from frame 5: not the first violation
    r = sequence_result("e", _rollout(T, dz, dtheta, dtip), T, SuccessCriteria())
    assert r.frames_played == 4 and r.ended_by == "object_rotation+fingers"
    dtheta[:] = 0.0
    r = sequence_result("f", _rollout(T, dz, dtheta, np.zeros(T)), T, SuccessCriteria())
    assert r.frames_played == 6 and r.ended_by == "object_position"


def test_aggregate_table_row():
    T = 4
    good = _rollout(T, np.full(T, 0.04), np.full(T, 0.5), np.full(T, 0.06))
    dz = np.array([0.0, 0.0, 0.3, 0.3])
    bad = _rollout(T, dz, np.zeros(T), np.zeros(T))
    crit = SuccessCriteria()
    results = [sequence_result("g", good, T, crit), sequence_result("b", bad, T, crit)]
    row = aggregate(results, [good, bad])
    assert row["success_rate"] == pytest.approx(50.0)
    assert row["T_err_success"] == pytest.approx(4.0)
    assert row["R_err_success"] == pytest.approx(0.5)
    assert row["E_finger_success"] == pytest.approx(6.0)
    # all frames: 4 good frames at 4 cm + 3 played bad frames (0, 0, 30 cm)
    assert row["T_err_all"] == pytest.approx(100 * (4 * 0.04 + 0.3) / 7)


def test_quat_angle_sign_invariant():
    q = _quat_z(np.array([0.7]))
    assert quat_angle(q, -q)[0] == pytest.approx(0.0, abs=1e-6)
    assert quat_angle(q, _quat_z(np.array([0.0])))[0] == pytest.approx(0.7)


def test_shape_errors():
    with pytest.raises(ValueError, match="object_rot"):
        frame_errors(np.zeros((3, 3)), np.zeros((2, 4)), np.zeros((3, 3)), np.zeros((3, 4)), np.zeros((3, 1, 3)), np.zeros((3, 1, 3)))


def test_table1_layout():
    from dexplore.eval.rollout import table1_markdown

    row = {"R_err_success": 0.474, "R_err_all": 0.452, "T_err_success": 3.77, "T_err_all": 3.65,
           "E_finger_success": 6.06, "E_finger_all": 6.04, "success_rate": 87.7}
    md = table1_markdown({"train": row, "test": dict(row, R_err_success=float("nan"))}, "inspire", "Dexplore")
    lines = md.splitlines()
    assert lines[2] == "| inspire | train | Dexplore | 0.474 / 0.452 | 3.77 / 3.65 | 6.06 / 6.04 | 87.7 |"
    assert lines[3].startswith("| inspire | test | Dexplore | - / 0.452 |")
