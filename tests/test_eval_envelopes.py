"""dexplore.eval.envelopes: a hand-built scope state whose envelopes and counts per group and
phase are known; a phase past a sequence's end is cut at it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dexplore.eval.envelopes import envelopes_by_phase, format_envelopes, write_envelopes

PHASES = {"lift": (0, 4), "move": (5, 9)}


def _state():
    s, f = 3, 10
    kappa = torch.zeros(s, f, 5)
    kappa[:, :5] = torch.tensor([0.10, 0.08, 1.0, 0.2, 4.0])  # lift
    kappa[:, 5:] = torch.tensor([0.08, 0.05, 0.5, 0.1, 1.0])  # move
    kappa[1] *= 0.5  # the second plate's envelopes are half as wide
    visits = torch.full((s, f), 10.0)
    fails = torch.zeros(s, f, 5)
    fails[0, 2, 1] = 5.0  # 5 episodes of plate_000 ended at frame 2 on criterion II
    rollouts = torch.zeros(s, f, 2)
    rollouts[:, :, 0] = 4.0
    rollouts[0, :5, 1] = 1.0  # a quarter of plate_000's lift rollouts failed
    return {"kappa": kappa, "visits": visits, "fails": fails, "rollouts": rollouts, "lengths": torch.tensor([10, 10, 8]),
            "sequence_names": ["plate_000", "plate_001", "cup_000"], "rse": True, "updates": 7}


def test_group_and_phase_means_are_the_known_ones(tmp_path):
    phases = {n: PHASES for n in ("plate_000", "plate_001", "cup_000")}
    res = envelopes_by_phase(_state(), phases, groups={"plates": ("plate_000", "plate_001"), "mugs": ("mug_000",)},
                             phase_names=("lift", "move", "retreat"), fixed=(0.12, 0.08, 1.0, 0.12, 1.0))
    assert set(res["groups"]) == {"plates", "all"}  # no mug in the state, no retreat label
    lift = res["groups"]["plates"]["lift"]
    assert lift["frames"] == 10
    np.testing.assert_allclose(lift["kappa"], [7.5, 6.0, 0.75, 15.0, 3.0], rtol=1e-6)  # cm, cm, rad, cm, pairs
    assert lift["failed_pct"] == pytest.approx(100.0 * 5 / 40)
    np.testing.assert_allclose(lift["ended_per_100_visits"], [0, 5.0, 0, 0, 0], atol=1e-9)  # 5 of 100 visits
    assert res["groups"]["plates"]["move"]["failed_pct"] == 0.0
    assert res["groups"]["all"]["move"]["frames"] == 5 + 5 + 3  # cup_000 has 8 frames: move cut at frame 7
    assert res["fixed_kappa"] == pytest.approx([12.0, 8.0, 1.0, 12.0, 1.0])
    write_envelopes(tmp_path, res)
    text = (tmp_path / "envelopes.txt").read_text()
    assert text.startswith("RSE, 7 updates") and "plates             lift     kappa  7.50 /  6.00" in text
    assert text == format_envelopes(res) + "\n"
