"""dexplore.sim kernels against NumPy/SciPy oracles (no Newton model needed)."""

import numpy as np
import pytest
import warp as wp
from scipy.spatial.transform import Rotation

from dexplore.sim import control as ck
from dexplore.sim.config import SimConfig, SimConfigError
from dexplore.sim.randomize import (group_shape_bins, restitution_solref, restitution_to_damping_ratio, sample_randomization,
                                    scale_bin_centres, solref_to_ke_kd)


@wp.kernel
def _angles(q_p: wp.quat, qs: wp.array[wp.quat], ref: wp.array[wp.vec3], out: wp.array[wp.vec3]):
    i = wp.tid()
    out[i] = ck.wrist_hinge_angles(q_p, qs[i], ref[i])


def test_wrist_euler_roundtrip_matches_scipy():
    rng = np.random.default_rng(3)
    n = 64
    q_p = Rotation.from_euler("z", 0.4)
    ang = rng.uniform([-3.0, -1.4, -3.0], [3.0, 1.4, 3.0], size=(n, 3))
    # oracle: parent * Rx Ry Rz is scipy's intrinsic "XYZ" sequence
    world = q_p * Rotation.from_euler("XYZ", ang)
    ref = ang + rng.choice([0.0, 2 * np.pi, -2 * np.pi], size=(n, 3)) + rng.normal(0, 0.05, (n, 3))
    out = wp.zeros(n, dtype=wp.vec3, device="cpu")
    wp.launch(_angles, dim=n, inputs=[wp.quat(*q_p.as_quat()), wp.array(world.as_quat(), dtype=wp.quat),
                                      wp.array(ref, dtype=wp.vec3)], outputs=[out], device="cpu")
    got = out.numpy()
    # same rotation
    back = q_p * Rotation.from_euler("XYZ", got)
    assert np.allclose((back.inv() * world).magnitude(), 0.0, atol=1e-4)
    # unwrapped to the reference branch: angles equal the generating ones shifted by the reference's 2 pi
    assert np.allclose(got, ang + 2 * np.pi * np.round((ref - ang) / (2 * np.pi)), atol=1e-3)


def test_randomization_reproducible_and_in_range():
    cfg = SimConfig(world_count=500, seed=7, shape_scale=(0.8**3, 1.0))  # the paper's full range
    a = sample_randomization(cfg, np.random.default_rng(cfg.seed))
    b = sample_randomization(cfg, np.random.default_rng(cfg.seed))
    c = sample_randomization(cfg, np.random.default_rng(8))
    for name in ("friction_scale", "restitution_scale", "density_scale", "shape_scale"):
        x = getattr(a, name)
        assert np.array_equal(x, getattr(b, name)), name
        assert not np.array_equal(x, getattr(c, name)), name
        lo, hi = getattr(cfg, name)
        assert x.shape == (500,) and x.min() >= lo and x.max() <= hi, name
    # shape scales are bin centres: 8 bins of width (1 - 0.512) / 8 over [0.512, 1]
    centres = scale_bin_centres(cfg)
    assert np.allclose(centres[0], 0.512 + 0.5 * 0.488 / 8)
    assert set(np.unique(a.shape_scale)) <= set(centres)
    off = sample_randomization(SimConfig(world_count=4, randomize=False), np.random.default_rng(0))
    assert np.all(off.density_scale == 1.0) and np.all(off.shape_scale == 1.0)
    # the default keeps the object at its nominal size (ADR's start) and randomizes its material
    dflt = sample_randomization(SimConfig(world_count=50), np.random.default_rng(0))
    assert np.all(dflt.shape_scale == 1.0) and np.all(dflt.shape_bin == 0) and dflt.density_scale.std() > 0


def test_shape_bins_grouped_within_object_runs():
    cfg = SimConfig(world_count=300, seed=3, shape_scale=(0.8**3, 1.0))
    rnd = sample_randomization(cfg, np.random.default_rng(cfg.seed))
    objs = np.repeat([2, 0, 2], [100, 120, 80])  # three runs; object 2 appears twice
    g = group_shape_bins(rnd, objs)
    assert np.array_equal(g.friction_scale, rnd.friction_scale) and np.array_equal(g.density_scale, rnd.density_scale)
    assert np.allclose(scale_bin_centres(cfg)[g.shape_bin], g.shape_scale)
    for a, b in ((0, 100), (100, 220), (220, 300)):
        assert np.all(np.diff(g.shape_bin[a:b]) >= 0)  # contiguous bins inside a run
        assert np.array_equal(np.sort(g.shape_scale[a:b]), np.sort(rnd.shape_scale[a:b]))  # same draws
    # runs of equal (object, bin): at most bins per object run, instead of about one per world
    key = objs * cfg.shape_scale_bins + g.shape_bin
    assert 1 + np.count_nonzero(np.diff(key)) <= 3 * cfg.shape_scale_bins
    assert 1 + np.count_nonzero(np.diff(objs * cfg.shape_scale_bins + rnd.shape_bin)) > 200


def test_restitution_map():
    # e = exp(-pi z / sqrt(1 - z^2)) inverted; check by substituting back
    e = np.array([0.2, 0.5, 0.7, 0.9])
    z = restitution_to_damping_ratio(e, 1e-3)
    assert np.allclose(np.exp(-np.pi * z / np.sqrt(1 - z**2)), e)
    tc, zz = restitution_solref(0.02, z)
    ke, kd = solref_to_ke_kd(tc, zz)
    # Newton's convert_solref: timeconst = 2 / kd, dampratio = kd / 2 * sqrt(1 / ke)
    assert np.allclose(2.0 / kd, tc) and np.allclose(kd / 2 * np.sqrt(1 / ke), zz)
    # MuJoCo stiffness 1 / (tc^2 z^2) stays that of the critically damped default 1 / 0.02^2
    assert np.allclose(1.0 / (tc**2 * zz**2), 1.0 / 0.02**2)


def test_config_validation():
    SimConfig(world_count=2).validate()
    with pytest.raises(SimConfigError, match="substeps"):
        SimConfig(world_count=2, substeps=0).validate()
    with pytest.raises(SimConfigError, match="cone"):
        SimConfig(world_count=2, cone="round").validate()
    assert SimConfig(world_count=1, substeps=8).physics_dt == pytest.approx(1 / 240)
