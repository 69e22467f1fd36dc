"""dexplore.eval.tracking: per phase of the reference, the fingertip error and how much wider
than the human's the robot hand is open, from hand-built rollouts whose values are known, and
from a real evaluation's recorded rollouts against the metrics' own fingertip error."""

from __future__ import annotations

import numpy as np
import pytest

from dexplore.eval.tracking import format_tracking, hand_tracking, rollout_tracking

PHASES = {"lift": (0, 9), "move": (10, 19), "release": (20, 29)}


def _rollout(radius_sim: np.ndarray, centre=(0.3, -0.1, 0.2), frames=None) -> dict:
    """5 reference fingertips 4 cm from the reference object's centre along +-x/+-y/+z; the robot's
    fingertips along the same directions at ``radius_sim`` (T,) [m] from the simulated object's
    centre, which sits 10 cm beside the reference's (the opening is measured from each own centre)."""
    t = len(radius_sim)
    dirs = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    ref_c = np.asarray(centre)
    sim_c = ref_c + [0.1, 0, 0]
    ref_pose = np.tile(np.r_[ref_c, 0, 0, 0, 1], (t, 1))
    sim_pose = np.tile(np.r_[sim_c, 0, 0, 0, 1], (t, 1))
    rtips = np.broadcast_to(ref_c + 0.04 * dirs, (t, 5, 3))
    tips = sim_c + radius_sim[:, None, None] * dirs
    return {"frames": np.arange(t) if frames is None else frames, "fingertips": tips, "ref_fingertips": rtips,
            "object_pose": sim_pose, "ref_object_pose": ref_pose}


def test_known_opening_and_error_per_phase():
    radius = np.r_[np.full(10, 0.06), np.full(10, 0.02), np.full(5, 0.04)]  # lift wide, move tight, release as human
    got = rollout_tracking(_rollout(radius), PHASES, ("lift", "move", "release", "retreat"))
    assert got["lift"]["opening_cm"] == pytest.approx(2.0) and got["move"]["opening_cm"] == pytest.approx(-2.0)
    assert got["release"]["opening_cm"] == pytest.approx(0.0, abs=1e-9)
    # each tip is off by its radial difference plus the 10 cm shift of the object along x
    d = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    for p, r in (("lift", 0.06), ("move", 0.02), ("release", 0.04)):
        expect = 100 * np.mean(np.linalg.norm([0.1, 0, 0] + (r - 0.04) * d, axis=1))
        assert got[p]["finger_err_cm"] == pytest.approx(expect)
    assert (got["lift"]["steps"], got["move"]["steps"], got["release"]["steps"]) == (10, 10, 5)
    assert got["retreat"] is None  # unlabelled
    # the frames, not the step index, place a step in a phase
    shifted = rollout_tracking(_rollout(radius, frames=np.arange(25) + 10), PHASES, ("lift", "move"))
    assert shifted["lift"] is None and shifted["move"]["opening_cm"] == pytest.approx(2.0)


def test_means_over_outcomes_and_groups():
    wide, tight = np.full(20, 0.05), np.full(20, 0.03)
    result = {"sequences": [{"name": "plate_000", "success": True, "ended_by": "", "frames_played": 20},
                            {"name": "plate_001", "success": False, "ended_by": "fingers", "frames_played": 8},
                            {"name": "cup_000", "success": False, "ended_by": "object_position", "frames_played": 12}],
              "rollouts": [_rollout(wide), _rollout(tight), _rollout(tight)]}
    track = hand_tracking(result, {"plate_000": PHASES, "plate_001": PHASES, "cup_000": PHASES},
                          groups={"plates": ("plate_000", "plate_001", "plate_002"), "mugs": ("mug_000",)},
                          phase_names=("lift", "move"))
    assert track["successes"]["rollouts"] == 1 and track["failures"]["rollouts"] == 2
    assert track["successes"]["phases"]["lift"]["opening_cm"] == pytest.approx(1.0)
    assert track["failures"]["phases"]["move"]["opening_cm"] == pytest.approx(-1.0)
    plates = track["groups"]["plates"]
    assert (plates["rollouts"], plates["successes"], plates["sequences"]) == (2, 1, ["plate_000", "plate_001"])
    assert plates["phases"]["lift"]["opening_cm"] == pytest.approx(0.0, abs=1e-9)  # +1 and -1
    assert "mugs" not in track["groups"]  # no member evaluated
    text = format_tracking(track)
    assert "plate_001" in text and "fingers" in text and "plates 1/2" in text
    with pytest.raises(ValueError, match="record=True"):
        hand_tracking({"sequences": result["sequences"], "rollouts": []}, {})


def test_real_rollouts_agree_with_the_metrics():
    """Phases covering every played frame: their step-weighted fingertip error is E_finger of the
    metrics over the whole recorded rollout."""
    import torch

    from dexplore.assets import load_hand
    from dexplore.data.corpus import Corpus, load_corpus
    from dexplore.data.processing import trim
    from dexplore.env import EnvConfig
    from dexplore.eval.metrics import frame_errors
    from dexplore.eval.rollout import evaluate
    from dexplore.sim.config import SimConfig

    ref = trim(load_corpus().get("box_000"), 0, 12)
    ref = ref.replace(meta={**ref.meta, "phases": {"lift": (0, 5), "move": (6, 11)}})

    class OpenHand:
        def bind(self, env):
            self.num_actions = env.num_actions

        def __call__(self, obs):
            a = torch.zeros(obs.shape[0], self.num_actions)
            a[:, 6:] = -1.0
            return a

    res = evaluate(OpenHand(), load_hand("inspire"), Corpus((ref,)), EnvConfig(device="cpu"),
                   SimConfig(world_count=1, substeps=2, iterations=8, ls_iterations=4), record=True)
    ro = res["rollouts"][0]
    track = hand_tracking(res, {"box_000": ref.meta["phases"]}, phase_names=("lift", "move"))
    got = track["rollouts"][0]["phases"]
    e = frame_errors(ro["object_pose"][:, :3], ro["object_pose"][:, 3:], ro["ref_object_pose"][:, :3],
                     ro["ref_object_pose"][:, 3:], ro["fingertips"], ro["ref_fingertips"])
    assert got["lift"]["steps"] + got["move"]["steps"] == len(ro["frames"]) == 11
    weighted = (got["lift"]["finger_err_cm"] * got["lift"]["steps"]
                + got["move"]["finger_err_cm"] * got["move"]["steps"]) / 11
    assert weighted == pytest.approx(100 * e.finger.mean(), rel=1e-5)
    assert got["lift"]["finger_err_cm"] > 0.1  # an open hand does not follow the human's
