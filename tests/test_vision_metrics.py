"""The vision metrics (contact ratio, vision success) against hand-computed rollouts, and the
spread of repeated rollouts."""

from __future__ import annotations

import numpy as np
import pytest

from dexplore.eval.rollout import repeat_spread
from dexplore.eval.vision import VisionCriteria, vision_result, vision_summary

DT = 0.1  # 10 Hz: min_hold_s 0.5 -> 5 steps


def _rollout():
    """12 steps: contact at steps 2..8 (7 steps), object lifted 5 cm at step 5, back at rest at the end."""
    contact = np.zeros(12, bool)
    contact[2:9] = True
    z = np.full(12, 0.10)
    z[4:7] = [0.12, 0.15, 0.13]
    speed = np.zeros(12)
    speed[3:8] = 0.3
    return contact, z, speed


def test_a_grasp_lift_and_place_succeeds():
    contact, z, speed = _rollout()
    r = vision_result(contact, z, speed, start_z=0.10, dt=DT)
    assert r.contact_ratio == pytest.approx(7 / 12)
    assert r.longest_hold_s == pytest.approx(0.7)
    assert r.success


def test_each_condition_fails_it():
    contact, z, speed = _rollout()
    broken = contact.copy()
    broken[5] = False  # holds of 3 and 3 steps: neither reaches 5
    r = vision_result(broken, z, speed, 0.10, DT)
    assert not r.success and r.longest_hold_s == pytest.approx(0.3) and r.contact_ratio == pytest.approx(6 / 12)
    flat = np.full(12, 0.10)  # touched but never lifted
    assert not vision_result(contact, flat, speed, 0.10, DT).success
    assert vision_result(contact, flat, speed, 0.10, DT, VisionCriteria(min_lift=0.0)).success
    dropped = z.copy()
    dropped[-1] = 0.05  # object ends 5 cm below its start (fell off the table)
    assert not vision_result(contact, dropped, speed, 0.10, DT).success
    moving = speed.copy()
    moving[-1] = 0.5  # still rolling at the end
    assert not vision_result(contact, z, moving, 0.10, DT).success
    assert not vision_result(contact, z, speed, 0.10, DT, diverged=True).success
    # the lift must happen during the hold: lifted only after contact ended
    late = np.full(12, 0.10)
    late[9:11] = 0.2
    assert not vision_result(contact, late, speed, 0.10, DT).success


def test_summary_pools_rollouts():
    contact, z, speed = _rollout()
    a = vision_result(contact, z, speed, 0.10, DT)
    b = vision_result(np.zeros(12, bool), z, speed, 0.10, DT)
    s = vision_summary([a, b])
    assert s["contact_ratio"] == pytest.approx(100 * (7 / 12) / 2)
    assert s["vision_success_rate"] == pytest.approx(50.0)
    with pytest.raises(ValueError, match="must be"):
        vision_result(contact, z[:5], speed, 0.10, DT)
    with pytest.raises(ValueError, match="min_hold_s"):
        VisionCriteria(min_hold_s=0).validate()


def test_repeat_spread_by_hand():
    """Two sequences, two repeats, one fingertip: sequence 0's repeats 2 cm apart (1 cm from their
    mean) for its 3 played steps, sequence 1's identical."""
    tips = np.zeros((4, 4, 1, 3))
    tips[:, 2, 0, 0] = 0.02  # repeat 1 of sequence 0 (column 1 * 2 + 0)
    tips[3, 2, 0, 0] = 1.0  # past sequence 0's played steps: ignored
    assert repeat_spread(tips, np.array([3, 4]), repeats=2) == pytest.approx((0.01 + 0.0) / 2)
