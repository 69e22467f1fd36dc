"""Contact-flag kernels against NumPy oracles."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

import dexplore_kernels as dk

wp.config.log_level = wp.LOG_WARNING


def test_contacts_from_force_vec_and_magnitude():
    rng = np.random.default_rng(0)
    f = rng.normal(0, 1.0, (3, 5, 3)).astype(np.float32)
    f[0, 0] = 0.0
    want = (np.linalg.norm(f, axis=-1) > 0.8).astype(np.float32)
    out = wp.zeros((3, 5), dtype=float)
    dk.contacts_from_force(wp.array(f, dtype=wp.vec3), 0.8, out)
    np.testing.assert_array_equal(out.numpy(), want)
    mag = np.linalg.norm(f, axis=-1).astype(np.float32)
    out2 = wp.zeros((3, 5), dtype=float)
    dk.contacts_from_force(wp.array(mag, dtype=float), 0.8, out2)
    np.testing.assert_array_equal(out2.numpy(), want)


def _scene(rng, n=3, hand=4, other=2):
    """n worlds of (hand bodies, object, other bodies); 2 shapes per body plus 1 static shape."""
    per = hand + 1 + other
    body_world = np.repeat(np.arange(n), per).astype(np.int32)
    slot = np.tile(np.r_[np.arange(hand), -1, -np.ones(other)], n).astype(np.int32)
    object_body = (np.arange(n) * per + hand).astype(np.int32)
    shape_body = np.r_[np.repeat(np.arange(n * per), 2), -1].astype(np.int32)
    return body_world, slot, object_body, shape_body


def _oracle(count, s0, s1, force, shape_body, body_world, slot, object_body, n, hand, thr):
    acc = np.zeros((n, hand))
    for c in range(count):
        if s0[c] < 0 or s1[c] < 0:
            continue
        b0, b1 = shape_body[s0[c]], shape_body[s1[c]]
        for bh, bo in ((b0, b1), (b1, b0)):
            if bh >= 0 and bo >= 0 and slot[bh] >= 0 and object_body[body_world[bh]] == bo:
                acc[body_world[bh], slot[bh]] += np.linalg.norm(force[c, :3])
                break
    return acc, (acc > thr).astype(np.float32)


@pytest.mark.parametrize("count", [0, 7, 40])
def test_contacts_from_list(count):
    rng = np.random.default_rng(count)
    n, hand = 3, 4
    body_world, slot, object_body, shape_body = _scene(rng, n, hand)
    cmax = 40
    s0 = rng.integers(-1, shape_body.shape[0], cmax).astype(np.int32)
    s1 = rng.integers(-1, shape_body.shape[0], cmax).astype(np.int32)
    # make a good share of the pairs hand-object pairs of the same world, in both orders
    for c in range(0, cmax, 2):
        w = rng.integers(0, n)
        hb = w * 7 + rng.integers(0, hand)
        ob = object_body[w]
        a, b = 2 * hb + rng.integers(0, 2), 2 * ob + rng.integers(0, 2)
        s0[c], s1[c] = (a, b) if c % 4 == 0 else (b, a)
    force = rng.normal(0, 1.0, (cmax, 6)).astype(np.float32)
    thr = 0.9
    body_force, contact = wp.full((n, hand), 5.0, dtype=float), wp.zeros((n, hand), dtype=float)
    dk.contacts_from_list(wp.array([count], dtype=wp.int32), wp.array(s0, dtype=wp.int32),
                          wp.array(s1, dtype=wp.int32), wp.array(force, dtype=wp.spatial_vector),
                          wp.array(shape_body, dtype=wp.int32), wp.array(body_world, dtype=wp.int32),
                          wp.array(slot, dtype=wp.int32), wp.array(object_body, dtype=wp.int32), thr,
                          body_force, contact)
    acc, flags = _oracle(count, s0, s1, force, shape_body, body_world, slot, object_body, n, hand, thr)
    np.testing.assert_allclose(body_force.numpy(), acc, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(contact.numpy(), flags)
    if count == 40:
        assert flags.sum() > 0  # the scene really exercises the scatter


def test_cross_world_contact_ignored():
    """A hand body of world 0 touching world 1's object is not a contact."""
    body_world, slot, object_body, shape_body = _scene(None, 2, 4)
    s0 = np.array([0], np.int32)                      # shape of body 0 (world 0, slot 0)
    s1 = np.array([2 * object_body[1]], np.int32)     # shape of world 1's object
    body_force, contact = wp.zeros((2, 4), dtype=float), wp.zeros((2, 4), dtype=float)
    dk.contacts_from_list(wp.array([1], dtype=wp.int32), wp.array(s0, dtype=wp.int32), wp.array(s1, dtype=wp.int32),
                          wp.array(np.ones((1, 6), np.float32), dtype=wp.spatial_vector),
                          wp.array(shape_body, dtype=wp.int32), wp.array(body_world, dtype=wp.int32),
                          wp.array(slot, dtype=wp.int32), wp.array(object_body, dtype=wp.int32), 0.1,
                          body_force, contact)
    assert contact.numpy().sum() == 0.0


def test_contacts_from_distance():
    d = np.array([[0.0, 0.004, 0.005, 0.2], [-0.01, 1.0, 0.0049, 0.006]], np.float32)
    out = wp.zeros((2, 4), dtype=float)
    dk.contacts_from_distance(wp.array(d, dtype=float), 0.005, out)
    np.testing.assert_array_equal(out.numpy(), (d < 0.005).astype(np.float32))
