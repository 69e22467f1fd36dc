"""Peak contact / constraint counts (dexplore.sim.peak_counts) on CPU: the kernels against NumPy,
a 2-world rollout's peaks, buffers sized from them, the measuring script; the solver tolerances
that go with the buffer sizes among the solver's options."""

import json
import subprocess
import sys
from pathlib import Path

import mujoco_warp
import numpy as np
import pytest
import warp as wp

from dexplore.assets.hands import load_hand
from dexplore.assets.objects import load_object
from dexplore.sim.config import SimConfig, SimConfigError
from dexplore.sim.peak_counts import (CAPACITY_OVERFLOWS, PeakCounter, count_world_contacts, fold_overflow, fold_peaks,
                                      fold_pool_overflow, sizes_from_peaks)
from dexplore.sim.world import HandObjectWorld

REPO = Path(__file__).resolve().parents[1]
PALM_DOWN = np.array([0.0, np.sqrt(0.5), 0.0, np.sqrt(0.5)])


def test_kernels_keep_running_maxima_like_numpy():
    rng = np.random.default_rng(0)
    nworld, pool = 3, 16
    counts = wp.zeros(nworld, dtype=int)
    peak_c, peak_e, totals = (wp.zeros(n, dtype=int) for n in (nworld, nworld, 2))
    want_c, want_e, want_t = np.zeros(nworld, int), np.zeros(nworld, int), np.zeros(2, int)
    for nacon in (5, 16, 0, 20):  # 20: more wanted than the pool holds (only 16 stored)
        world = rng.integers(0, nworld, pool)
        nefc = rng.integers(0, 50, nworld)
        ncol = int(rng.integers(0, 30))
        a_nacon, a_ncol = wp.array([nacon], dtype=int), wp.array([ncol], dtype=int)
        wp.launch(count_world_contacts, dim=pool, inputs=[a_nacon, wp.array(world, dtype=int)], outputs=[counts])
        wp.launch(fold_peaks, dim=nworld, inputs=[counts, wp.array(nefc, dtype=int), a_nacon, a_ncol],
                  outputs=[peak_c, peak_e, totals])
        want_c = np.maximum(want_c, np.bincount(world[:min(nacon, pool)], minlength=nworld))
        want_e = np.maximum(want_e, nefc)
        want_t = np.maximum(want_t, [nacon, ncol])
        assert counts.numpy().tolist() == [0] * nworld  # cleared for the next substep
    assert peak_c.numpy().tolist() == want_c.tolist()
    assert peak_e.numpy().tolist() == want_e.tolist()
    assert totals.numpy().tolist() == want_t.tolist()


def _rollout(cfg: SimConfig) -> dict:
    """Both worlds' palms pressed on their object (box, sphere), then 8 steps of seeded random
    actions, the peaks counted after every substep."""
    hand = load_hand("inspire")
    w = HandObjectWorld.build(hand, [load_object("box"), load_object("sphere")], np.array([0, 1]), cfg)
    counter = PeakCounter(w.solver)
    w.substep_probe = counter
    n = cfg.world_count
    r = np.array([o.rest_height for o in w.objects])
    wrist = np.stack([[-0.12, 0.0, ri + 0.061 - 0.024, *PALM_DOWN] for ri in r])
    fq = np.tile(np.clip(0.0, w.layout.finger_lower, w.layout.finger_upper), (n, 1))
    obj = np.stack([[0, 0, ri, 0, 0, 0, 1.0] for ri in r])
    w.reset(np.ones(n, bool), wrist, fq, obj)
    rng = np.random.default_rng(1)
    flags = np.zeros(n, np.int64)
    for _ in range(8):
        w.actions.assign(rng.uniform(-1, 1, (n, w.action_dim)).astype(np.float32))
        w.step()
        flags |= w.overflow.numpy()  # the world's own flags: what training logs
    return {**counter.summary(), "world_overflow": flags.tolist()}


def test_a_rollout_fits_buffers_sized_from_its_own_peaks(tmp_path):
    base_cfg = SimConfig(world_count=2, substeps=2, randomize=False)
    peaks = _rollout(base_cfg)
    assert peaks["nconmax"] == base_cfg.nconmax and peaks["njmax"] == base_cfg.njmax
    # hulls on the table and the palm on the object: several contacts per world, 3 rows each
    assert min(peaks["contacts_per_world"]) >= 2 and peaks["peak_constraints_per_world"] >= 6
    assert peaks["peak_contacts_total"] < peaks["naconmax"] and peaks["peak_constraints_per_world"] < peaks["njmax"]
    assert not peaks["overflow"] and peaks["world_overflow"] == [0, 0]
    f = tmp_path / "peaks.json"
    f.write_text(json.dumps(peaks))
    nconmax, njmax = sizes_from_peaks(peaks, 0.25)
    assert nconmax < base_cfg.nconmax and njmax < base_cfg.njmax
    sized = _rollout(SimConfig(world_count=2, substeps=2, randomize=False, capacity_file=str(f)))
    assert (sized["nconmax"], sized["njmax"]) == (nconmax, njmax)  # the file set the buffers
    assert not sized["overflow"]
    assert sized["peak_contacts_total"] <= sized["naconmax"]
    # a pool of one contact per world is too small for the same rollout, and the counter says so
    tiny = _rollout(SimConfig(world_count=2, substeps=2, randomize=False, nconmax=1))
    assert tiny["overflow"] and tiny["peak_contacts_total"] > tiny["naconmax"]
    # ... and so do the world's flags: a pool overflow is every world's (MuJoCo Warp's NARROWPHASE bit)
    assert all(f & int(mujoco_warp.OverflowType.NARROWPHASE) for f in tiny["world_overflow"])
    # too few constraint rows for the contacts: NEFC in the worlds that lack them
    rows = _rollout(SimConfig(world_count=2, substeps=2, randomize=False, njmax=4))
    assert rows["peak_constraints_per_world"] > 4
    want = [int(mujoco_warp.OverflowType.NEFC) if c > 4 else 0 for c in rows["constraints_per_world"]]
    assert [f & int(mujoco_warp.OverflowType.NEFC) for f in rows["world_overflow"]] == want


def _pressed_reset(cfg: SimConfig) -> HandObjectWorld:
    """Both worlds reset with the palm pressed on their object (box, sphere), no step taken."""
    w = HandObjectWorld.build(load_hand("inspire"), [load_object("box"), load_object("sphere")], np.array([0, 1]), cfg)
    r = np.array([o.rest_height for o in w.objects])
    wrist = np.stack([[-0.12, 0.0, ri + 0.061 - 0.024, *PALM_DOWN] for ri in r])
    fq = np.tile(np.clip(0.0, w.layout.finger_lower, w.layout.finger_upper), (2, 1))
    w.reset(np.ones(2, bool), wrist, fq, np.stack([[0, 0, ri, 0, 0, 0, 1.0] for ri in r]))
    return w


@pytest.mark.parametrize("reset_collision", ["reset_worlds", "every_world"])
def test_a_reset_whose_collision_pass_overflows_flags_its_worlds(reset_collision):
    narrow = int(mujoco_warp.OverflowType.NARROWPHASE)
    fits = _pressed_reset(SimConfig(world_count=2, substeps=2, randomize=False, reset_collision=reset_collision))
    assert fits.overflow.numpy().tolist() == [0, 0] and fits.contacts.numpy().sum() > 0
    # one contact per world cannot hold the pressed palm's and the hulls' contacts: the reset's
    # own pass drops some, before any step, and both worlds say so (the pool is shared)
    tiny = _pressed_reset(SimConfig(world_count=2, substeps=2, randomize=False, nconmax=1,
                                    reset_collision=reset_collision))
    assert all(int(f) & narrow for f in tiny.overflow.numpy())
    tiny.step()  # a step starts its flags afresh: the substeps' own overflow only
    assert all(int(f) & narrow for f in tiny.overflow.numpy())


def test_fold_overflow_keeps_the_capacity_bits_like_numpy():
    rng = np.random.default_rng(2)
    flags = wp.zeros(4, dtype=wp.int32)
    want = np.zeros(4, np.int64)
    for _ in range(3):
        bits = rng.integers(0, 4096, 4)
        wp.launch(fold_overflow, dim=4, inputs=[wp.array(bits, dtype=int), CAPACITY_OVERFLOWS], outputs=[flags])
        want |= bits & CAPACITY_OVERFLOWS
    assert flags.numpy().tolist() == want.tolist()
    T = mujoco_warp.OverflowType
    assert CAPACITY_OVERFLOWS & T.NEFC and CAPACITY_OVERFLOWS & T.NARROWPHASE
    assert not CAPACITY_OVERFLOWS & (T.ITERATIONS | T.LS_ITERATIONS)  # iteration limits bind by design


def test_fold_pool_overflow_sets_the_pool_bits_like_numpy():
    T = mujoco_warp.OverflowType
    rng = np.random.default_rng(3)
    for nacon, ncollision in ((3, 3), (9, 3), (3, 9), (9, 9), (8, 8)):  # naconmax 8: 9 is one too many
        start = rng.integers(0, 4096, 3)
        flags = wp.array(start.astype(np.int32), dtype=wp.int32)
        wp.launch(fold_pool_overflow, dim=3, inputs=[wp.array([nacon], dtype=int), wp.array([ncollision], dtype=int), 8],
                  outputs=[flags])
        want = start | (int(T.NARROWPHASE) if nacon > 8 else 0) | (int(T.BROADPHASE) if ncollision > 8 else 0)
        assert flags.numpy().tolist() == want.tolist()


def test_training_logs_the_worlds_that_overflowed():
    import torch

    from dexplore.data.corpus import Corpus, load_corpus
    from dexplore.env import DexploreEnv, EnvConfig

    c = load_corpus()
    env = DexploreEnv(load_hand("inspire"), Corpus((c.get("box_000"),)), EnvConfig(world_count=2, device="cpu"),
                      SimConfig(world_count=2, substeps=2, iterations=8, ls_iterations=4, randomize=False, njmax=4))
    logged = []
    for _ in range(4):
        log = env.step(torch.zeros(2, env.num_actions))[3]["log"]
        assert float(log["overflow_worlds"]) == float((env.world.overflow.numpy() != 0).sum())
        logged.append(float(log["overflow_worlds"]))
    assert max(logged) > 0  # 4 rows cannot hold a grasp's contacts


def test_a_bad_capacity_file_is_refused_in_one_line(tmp_path):
    bad = tmp_path / "peaks.json"
    bad.write_text('{"worlds": 2}')
    with pytest.raises(SimConfigError, match=f"capacity_file {bad}: a capacity measurement needs"):
        SimConfig(world_count=1, capacity_file=str(bad)).validate()
    with pytest.raises(SimConfigError, match="cannot read"):
        SimConfig(world_count=1, capacity_file=str(tmp_path / "missing.json")).validate()
    bad.write_text("{")
    with pytest.raises(SimConfigError, match="not JSON"):
        SimConfig(world_count=1, capacity_file=str(bad)).validate()


def test_measure_capacity_script_writes_the_peaks(tmp_path):
    out = tmp_path / "peaks.json"
    subprocess.run([sys.executable, str(REPO / "experiments" / "measure_capacity.py"), "--device", "cpu", "--worlds",
                    "2", "--steps", "2", "--out", str(out)], check=True, capture_output=True, timeout=600)
    peaks = json.loads(out.read_text())
    assert peaks["worlds"] == 2 and peaks["steps"] == 2 and peaks["policy"] is None
    assert 0 < peaks["peak_contacts_total"] < peaks["naconmax"] and len(peaks["constraints_per_world"]) == 2


def test_solver_tolerances_reach_mujoco_warp():
    """SimConfig.tolerance / ls_tolerance: 0 keeps MuJoCo Warp's own (1e-6 and 0.01), a value is passed through."""
    hand, box = load_hand("inspire"), [load_object("box")]
    for kw, want in (({}, (1e-6, 0.01)), ({"tolerance": 1e-4, "ls_tolerance": 0.05}, (1e-4, 0.05))):
        w = HandObjectWorld.build(hand, box, np.array([0]), SimConfig(world_count=1, substeps=2, **kw))
        opt = w.solver.mjw_model.opt
        assert (float(opt.tolerance.numpy()[0]), float(opt.ls_tolerance.numpy()[0])) == pytest.approx(want)
    with pytest.raises(SimConfigError, match="tolerance and ls_tolerance must be >= 0"):
        SimConfig(world_count=1, tolerance=-1.0).validate()


def test_evaluation_marks_the_rollouts_that_overflowed():
    import torch

    from dexplore.data.corpus import Corpus, load_corpus
    from dexplore.data.processing import trim
    from dexplore.env import EnvConfig
    from dexplore.eval.rollout import evaluate

    c = load_corpus()
    corpus = Corpus((trim(c.get("box_000"), 20, 32), trim(c.get("cylinder_000"), 20, 32)))  # frames in contact

    class Hold:
        def bind(self, env):
            self.actions = env.num_actions

        def __call__(self, obs):
            return torch.zeros(obs.shape[0], self.actions)

    counts = {}
    for njmax in (400, 4):
        out = evaluate(Hold(), load_hand("inspire"), corpus, EnvConfig(device="cpu"),
                       SimConfig(world_count=2, substeps=2, iterations=8, ls_iterations=4, njmax=njmax))
        counts[njmax] = out["overall"]["overflowed_rollouts"]
        assert counts[njmax] == sum(r["overflowed"] for r in out["sequences"])
    assert counts[400] == 0 and counts[4] > 0
