"""experiments/profile_step.py on CPU: nested phases are timed exclusively, and a 2-world run
writes every phase with positive times that add up to the profiled total."""

import json
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "experiments"))
try:
    import profile_step
finally:
    sys.path.pop(0)


class _Stage:
    def inner(self):
        time.sleep(0.02)

    def outer(self):
        time.sleep(0.03)
        self.inner()
        self.inner()


def test_nested_phases_are_exclusive_and_restored():
    prof = profile_step.PhaseProfiler("cpu")
    st = _Stage()
    prof.instrument(st, "outer", "outer")
    prof.instrument(st, "inner", "inner")
    prof.active = True
    st.outer()
    prof.active = False
    secs, calls = prof.exclusive()
    assert calls == {"outer": 1, "inner": 2}
    assert secs["inner"] == pytest.approx(0.04, abs=0.015)
    assert secs["outer"] == pytest.approx(0.03, abs=0.015)  # its own sleep, not the inner ones
    prof.restore()
    assert "outer" not in vars(st) and "inner" not in vars(st)  # back to the class's methods
    # an opaque phase keeps the time of what it calls
    opaque = profile_step.PhaseProfiler("cpu")
    opaque.instrument(st, "outer", "outer", opaque=True)
    opaque.instrument(st, "inner", "inner")
    opaque.active = True
    st.outer()
    opaque.restore()
    secs, calls = opaque.exclusive()
    assert calls == {"outer": 1} and secs["outer"] == pytest.approx(0.07, abs=0.02)


def test_a_two_world_cpu_profile_has_every_phase(tmp_path):
    out = tmp_path / "profile.json"
    solve_before = profile_step.mjw_solver.solve
    profile_step.main(["--device", "cpu", "--worlds", "2", "--steps", "1", "--out", str(out)])
    res = json.loads(out.read_text())
    assert set(res["phases"]) == set(profile_step.PHASES)
    for name in profile_step.EVERY_STEP:
        assert res["calls"][name] >= 1 and res["phases"][name] > 0, name
    assert res["calls"]["collision_narrowphase"] == 4  # one per substep
    # exclusive phases do not overlap: the loop's time outside them is not negative
    assert res["phases"]["python_overhead"] >= 0
    assert sum(res["phases"].values()) == pytest.approx(res["total_s"], rel=1e-6)
    assert res["uninstrumented_s"] > 0 and res["worlds"] == 2 and res["policy"] is None
    assert profile_step.mjw_solver.solve is solve_before  # MuJoCo Warp's functions are put back
    g = res["graphed"]
    assert all(g[name] > 0 for name in profile_step.GRAPHED)
    assert 0 <= g["reset_worlds"] <= 2
    # four substeps hold four collision passes and more: the physics costs more than one pass
    assert g["physics_advance"] > g["collision_every_world"]
