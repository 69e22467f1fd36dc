"""Contact flags from a MuJoCo-Warp style contact list against a NumPy oracle."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

import dexplore_kernels as dk

wp.config.log_level = wp.LOG_WARNING


def _scene(rng, n=3, per=6, geoms=7, slots=40):
    """n worlds of ``per`` bodies (object = local 5, bodies 0..3 are contact bodies in columns
    2, 0, 3, 1; local 4 is not one), one shape per body plus a static shape; per world a random
    geom -> shape table; a random contact list with dead slots past the count."""
    shapes = n * per + 1
    shape_body = np.r_[np.arange(n * per), -1].astype(np.int32)  # last shape: static (ground)
    body_world_start = (np.arange(n) * per).astype(np.int32)
    body_slot = np.array([2, 0, 3, 1, -1, -1], np.int32)
    g2s = np.full((n, geoms), -1, np.int32)
    for w in range(n):
        g2s[w, :per] = rng.permutation(per) + w * per
        g2s[w, per] = shapes - 1
    geom = rng.integers(-1, geoms, (slots, 2)).astype(np.int32)
    world = rng.integers(0, n, slots).astype(np.int32)
    world[:3] = [0, 1, 2]
    geom[:3] = [[int(np.flatnonzero(g2s[w] == w * per + 5)[0]), int(np.flatnonzero(g2s[w] == w * per + 1)[0])]
                for w in range(3)]  # guaranteed hand-object pairs
    dist = rng.uniform(-0.01, 0.02, slots).astype(np.float32)
    dist[:3] = -0.001
    return shape_body, body_world_start, body_slot, g2s, geom, world, dist


def _oracle(count, geom, dist, world, g2s, shape_body, bws, obj, slot, max_dist, n, b):
    out = np.zeros((n, b), np.float32)
    for c in range(count):
        w, (g0, g1) = world[c], geom[c]
        if dist[c] > max_dist or g0 < 0 or g1 < 0:
            continue
        s0, s1 = g2s[w, g0], g2s[w, g1]
        if s0 < 0 or s1 < 0 or shape_body[s0] < 0 or shape_body[s1] < 0:
            continue
        l0, l1 = shape_body[s0] - bws[w], shape_body[s1] - bws[w]
        other = l1 if l0 == obj else l0 if l1 == obj else -1
        if 0 <= other < len(slot) and slot[other] >= 0:
            out[w, slot[other]] = 1.0
    return out


@pytest.mark.parametrize("count", [0, 25, 40])
def test_contacts_from_mujoco_matches_oracle(count):
    rng = np.random.default_rng(count)
    shape_body, bws, slot, g2s, geom, world, dist = _scene(rng)
    n, b, max_dist = len(bws), 4, 0.005
    out = wp.full((n, b), 7.0, dtype=float)  # stale values must be cleared
    dk.contacts_from_mujoco(wp.array([count], dtype=wp.int32), wp.array(geom, dtype=wp.vec2i),
                            wp.array(dist, dtype=float), wp.array(world, dtype=wp.int32),
                            wp.array(g2s, dtype=wp.int32), wp.array(shape_body, dtype=wp.int32),
                            wp.array(bws, dtype=wp.int32), 5, wp.array(slot, dtype=wp.int32), max_dist, out)
    want = _oracle(count, geom, dist, world, g2s, shape_body, bws, 5, slot, max_dist, n, b)
    np.testing.assert_array_equal(out.numpy(), want)
    if count:
        assert want[0, 0] == want[1, 0] == want[2, 0] == 1.0  # local body 1 -> column 0 in each world
        assert 0 < want.sum() < want.size


def test_contact_with_another_worlds_object_is_ignored():
    rng = np.random.default_rng(9)
    shape_body, bws, slot, g2s, _, _, _ = _scene(rng)
    # a world-1 slot whose shapes both belong to world 0 (object and body 0): no world-1 object
    g_obj = int(np.flatnonzero(g2s[0] == 5)[0])
    g_hand = int(np.flatnonzero(g2s[0] == 0)[0])
    g2s[1] = g2s[0]
    out = wp.zeros((3, 4), dtype=float)
    dk.contacts_from_mujoco(wp.array([1], dtype=wp.int32), wp.array([[g_obj, g_hand]], dtype=wp.vec2i),
                            wp.array([-0.001], dtype=float), wp.array([1], dtype=wp.int32),
                            wp.array(g2s, dtype=wp.int32), wp.array(shape_body, dtype=wp.int32),
                            wp.array(bws, dtype=wp.int32), 5, wp.array(slot, dtype=wp.int32), 0.005, out)
    assert out.numpy().sum() == 0.0


def test_contacts_from_mujoco_rejects_bad_arrays():
    ok = dict(contact_count=wp.zeros(1, dtype=wp.int32), contact_geom=wp.zeros(4, dtype=wp.vec2i),
              contact_dist=wp.zeros(4, dtype=float), contact_world=wp.zeros(4, dtype=wp.int32),
              geom_to_shape=wp.zeros((2, 3), dtype=wp.int32), shape_body=wp.zeros(5, dtype=wp.int32),
              body_world_start=wp.zeros(2, dtype=wp.int32), object_body=1, body_slot=wp.zeros(3, dtype=wp.int32),
              max_dist=0.0, contacts=wp.zeros((2, 2), dtype=float))
    dk.contacts_from_mujoco(**ok)
    for name, bad, msg in (("contact_dist", wp.zeros(3, dtype=float), "contact_dist: expected shape"),
                           ("contacts", wp.zeros((2, 2), dtype=wp.int32), "contacts: expected dtype"),
                           ("geom_to_shape", wp.zeros((3, 3), dtype=wp.int32), "geom_to_shape: expected shape")):
        with pytest.raises(dk.KernelArgumentError, match=msg):
            dk.contacts_from_mujoco(**{**ok, name: bad})
