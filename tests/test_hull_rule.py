"""The per-object hull rule (dexplore.assets.hull_rule, SimConfig.hull_rule "shape"): its choices
on the bundled library, determinism and caching (keyed by the rule's parameters, the same across
processes), its CoACD branch on a small L, and a world built with it."""

import hashlib
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from dexplore.assets import convex, hull_rule
from dexplore.assets.hull_rule import HullRule, coacd_threshold, rule_hulls, solidity
from dexplore.assets.objects import load_object, object_names

ONE_HULL = {"box", "sphere", "cylinder", "apple"}
"""Library objects of solidity >= 0.95 (measured 2026-12-20: apple 0.985, the others 1.0)."""


def _digest(hulls) -> str:
    h = hashlib.sha256()
    for v, f in hulls:
        h.update(np.ascontiguousarray(v).tobytes())
        h.update(np.ascontiguousarray(f).tobytes())
    return h.hexdigest()


def test_the_default_rule_on_the_library(tmp_path):
    for name in object_names():
        o = load_object(name)
        got = rule_hulls(o.mesh, o.hulls, HullRule(), cache_dir=tmp_path)
        if name in ONE_HULL:
            assert solidity(o.mesh) >= 0.95 and len(got) == 1, name
            hull = trimesh.Trimesh(*got[0], process=False)
            assert hull.is_watertight and hull.is_convex
            assert hull.volume == pytest.approx(o.mesh.convex_hull.volume, rel=1e-6)
        else:
            assert solidity(o.mesh) < 0.95, name
            assert _digest(got) == _digest(o.hulls), name  # branch 3: its own hulls, untouched
    assert len(load_object("apple").hulls) == 10  # the one object the default rule re-hulls


def test_same_hulls_twice_from_the_cache_and_in_another_process(tmp_path, monkeypatch):
    o = load_object("apple")
    first = rule_hulls(o.mesh, o.hulls, HullRule(), cache_dir=tmp_path)
    files = sorted(tmp_path.glob("rule-*.npz"))
    assert len(files) == 1

    def no_qhull(*a, **k):
        raise AssertionError("the second call must come from the cache")

    monkeypatch.setattr(hull_rule.trimesh.convex, "convex_hull", no_qhull)
    assert _digest(rule_hulls(o.mesh, o.hulls, HullRule(), cache_dir=tmp_path)) == _digest(first)
    monkeypatch.undo()
    other = tmp_path / "other"
    code = ("import hashlib, numpy as np; from pathlib import Path\n"
            "from dexplore.assets.objects import load_object\n"
            "from dexplore.assets.hull_rule import HullRule, rule_hulls\n"
            "o = load_object('apple'); h = hashlib.sha256()\n"
            f"for v, f in rule_hulls(o.mesh, o.hulls, HullRule(), cache_dir=Path({str(other)!r})):\n"
            "    h.update(np.ascontiguousarray(v).tobytes()); h.update(np.ascontiguousarray(f).tobytes())\n"
            "print(h.hexdigest())\n")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, timeout=300)
    assert out.stdout.strip().splitlines()[-1] == _digest(first)


def test_the_cache_key_covers_every_rule_parameter(tmp_path):
    o = load_object("box")
    for rule in (HullRule(), HullRule(convex_solidity=0.96), HullRule(tolerance=0.004), HullRule(max_hulls=8)):
        assert len(rule_hulls(o.mesh, o.hulls, rule, cache_dir=tmp_path)) == 1
    assert len(list(tmp_path.glob("rule-*.npz"))) == 4


def _l_shape() -> trimesh.Trimesh:
    a = trimesh.creation.box(extents=(0.08, 0.03, 0.03))
    b = trimesh.creation.box(extents=(0.03, 0.08, 0.03))
    a.apply_translation((0.025, 0.0, 0.0))
    b.apply_translation((0.0, 0.025, 0.0))
    return trimesh.boolean.union([a, b], engine="manifold")


def test_a_concave_object_gets_coacd_at_its_own_threshold(tmp_path):
    mesh = _l_shape()
    assert solidity(mesh) < 0.95
    rule = HullRule(tolerance=0.005, max_hulls=4)
    t = coacd_threshold(mesh, rule.tolerance)
    assert t == pytest.approx(0.005 / 0.08)
    assert coacd_threshold(mesh, 1e-6) == 0.01 and coacd_threshold(mesh, 1.0) == 1.0  # clipped
    calls = convex.COACD_CALLS
    hulls = rule_hulls(mesh, [], rule, cache_dir=tmp_path)
    assert convex.COACD_CALLS == calls + 1 and 2 <= len(hulls) <= 4
    assert (tmp_path / f"{convex.mesh_hash(mesh, convex.coacd_params(4, t))}.npz").is_file()
    assert _digest(rule_hulls(mesh, [], HullRule(tolerance=0.005, max_hulls=4), cache_dir=tmp_path)) == _digest(hulls)
    assert convex.COACD_CALLS == calls + 1
    # without a tolerance a concave object keeps the hulls it came with
    own = [(np.zeros((4, 3), np.float32), np.zeros((4, 3), np.int32))]
    assert rule_hulls(mesh, own, HullRule(), cache_dir=tmp_path) == tuple(own)
    with pytest.raises(ValueError, match="max_hulls must be >= 1"):
        rule_hulls(mesh, own, HullRule(max_hulls=0), cache_dir=tmp_path)


def test_a_world_with_the_shape_rule_collides_one_apple_hull(tmp_path, monkeypatch):
    from dexplore.assets.hands import load_hand
    from dexplore.sim.builder import OBJECT_LABEL, TABLE_LABEL
    from dexplore.sim.collision_filter import pair_counts
    from dexplore.sim.config import SimConfig, SimConfigError
    from dexplore.sim.world import HandObjectWorld

    monkeypatch.setenv("DEXPLORE_CACHE", str(tmp_path))
    hand, apple = load_hand("inspire"), load_object("apple")
    got = {}
    for rule in ("pinned", "shape"):
        w = HandObjectWorld.build(hand, [apple], np.array([0]), SimConfig(world_count=1, substeps=2, randomize=False,
                                                                          hull_rule=rule))
        got[rule] = (pair_counts(w.solver, w.model, 0, TABLE_LABEL, OBJECT_LABEL), float(w._base_mass[0]))
    (pinned, m_pinned), (shape, m_shape) = got["pinned"], got["shape"]
    assert pinned["hull_table"] == 10 and shape["hull_table"] == 1
    assert shape["hand_hull"] * 10 == pinned["hand_hull"]
    # one hull holds the whole convex hull: at most 1/s - 1 more mass at the same density
    assert 1.0 < m_shape / m_pinned < 1.0 / solidity(apple.mesh) + 1e-3
    with pytest.raises(SimConfigError, match="hull_rule 'auto' is not one of pinned, shape"):
        SimConfig(world_count=1, hull_rule="auto").validate()
