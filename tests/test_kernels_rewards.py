"""The fused reward kernel against a NumPy oracle of every term, error and the total."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp
from scipy.spatial.transform import Rotation

import dexplore_kernels as dk

wp.config.log_level = wp.LOG_WARNING


def make_case(rng, n=3, s=2, f=6, kh=5, kr=4, b=3, mk=3, mc=2, a=4, dq=5, p=None):
    """Random robot state + reference + map, as NumPy (dict) and Warp objects; robot D at
    ``p`` (default ``kr``) query points, the keypoints first."""
    quat = lambda *shape: Rotation.random(int(np.prod(shape)), random_state=rng).as_quat().reshape(*shape, 4)
    c = dict(
        seq=rng.integers(0, s, n).astype(np.int32),
        frame=rng.integers(0, f + 2, n).astype(np.int32),   # some past the end: clamped
        kp=rng.normal(0, 0.1, (n, kr, 3)), root=np.concatenate([rng.normal(0, 0.1, (n, 3)), quat(n)], -1),
        obj=np.concatenate([rng.normal(0, 0.1, (n, 3)), quat(n)], -1), D=rng.normal(0, 0.05, (n, kr if p is None else p, 3)),
        C=rng.integers(0, 2, (n, b)).astype(np.float32), act=rng.normal(size=(n, a)), pact=rng.normal(size=(n, a)),
        qd=rng.normal(size=(n, dq)), pqd=rng.normal(size=(n, dq)),
        rkp=rng.normal(0, 0.1, (s, f, kh, 3)), rwrist=quat(s, f),
        robj=np.concatenate([rng.normal(0, 0.1, (s, f, 3)), quat(s, f)], -1),
        rD=rng.normal(0, 0.05, (s, f, kh, 3)), rdist=rng.uniform(-0.02, 0.4, (s, f, kh)),
        rC=rng.integers(0, 2, (s, f, kh)).astype(np.float32), manip=rng.integers(0, 2, (s, f)).astype(np.int32),
        length=rng.integers(2, f + 1, s).astype(np.int32),
        mrobot=rng.choice(kr, mk, replace=False).astype(np.int32), mref=rng.choice(kh, mk, replace=False).astype(np.int32),
        crobot=rng.choice(b, mc, replace=False).astype(np.int32), cref=rng.choice(kh, mc, replace=False).astype(np.int32),
        align=Rotation.random(random_state=rng).as_quat(),
    )
    ref = dk.ReferenceArrays(
        keypoints=wp.array(c["rkp"], dtype=wp.vec3), wrist_rot=wp.array(c["rwrist"], dtype=wp.quat),
        obj_pose=wp.array(c["robj"], dtype=wp.transform), surf_vec=wp.array(c["rD"], dtype=wp.vec3),
        surf_dist=wp.array(c["rdist"], dtype=float), contact=wp.array(c["rC"], dtype=float),
        manip=wp.array(c["manip"], dtype=wp.int32), length=wp.array(c["length"], dtype=wp.int32))
    kmap = dk.KeypointMap(robot=wp.array(c["mrobot"], dtype=wp.int32), ref=wp.array(c["mref"], dtype=wp.int32),
                          contact_robot=wp.array(c["crobot"], dtype=wp.int32),
                          contact_ref=wp.array(c["cref"], dtype=wp.int32), wrist_align=tuple(c["align"]))
    ref.validate()
    kmap.validate(kr, b, kh)
    return c, ref, kmap


def geodesic(q0, q1):
    return (Rotation.from_quat(q0).inv() * Rotation.from_quat(q1)).magnitude()


def reward_oracle(c, weights, lambdas, dt, dist_scale, floor, wfloor=0.0):
    n = c["seq"].shape[0]
    terms, total, errors = np.zeros((n, 9)), np.zeros(n), np.zeros((n, 5))
    for w in range(n):
        s = c["seq"][w]
        f = min(c["frame"][w], c["length"][s] - 1)
        wk = max(wfloor, min(1.0, np.maximum(c["rdist"][s, f], 0).min() / dist_scale))
        we = floor / max(wk, floor)
        ej2 = np.mean(np.sum((c["rkp"][s, f, c["mref"]] - c["kp"][w, c["mrobot"]]) ** 2, -1))
        ed2 = np.mean(np.sum((c["rD"][s, f, c["mref"]] - c["D"][w, c["mrobot"]]) ** 2, -1))
        target = (Rotation.from_quat(c["rwrist"][s, f]) * Rotation.from_quat(c["align"])).as_quat()
        erh = geodesic(c["root"][w, 3:], target)
        ep = np.linalg.norm(c["obj"][w, :3] - c["robj"][s, f, :3])
        ero = geodesic(c["obj"][w, 3:], c["robj"][s, f, 3:])
        dc = c["rC"][s, f, c["cref"]] - c["C"][w, c["crobot"]]
        x = np.array([ej2, erh ** 2, ep ** 2, ero ** 2, ed2, np.mean(dc ** 2), np.mean((c["act"][w] - c["pact"][w]) ** 2),
                      np.mean(c["qd"][w] ** 2), np.mean(((c["qd"][w] - c["pqd"][w]) / dt) ** 2)])
        sc = np.array([wk, wk, 1, 1, 1, 1, we, we, we])
        terms[w] = np.exp(-sc * lambdas * x)
        total[w] = (weights * terms[w]).sum()
        errors[w] = [np.sqrt(ej2), ep, ero, np.sqrt(ed2), np.sum(np.abs(dc) > 0.5)]
    return terms, total, errors


def run_rewards(c, ref, kmap, weights, lambdas, dt=1 / 30, dist_scale=0.2, floor=0.1, wfloor=0.0):
    n = c["seq"].shape[0]
    f32 = lambda x: wp.array(np.asarray(x, np.float32), dtype=float)
    out_t, out_r, out_e = wp.zeros((n, 9), dtype=float), wp.zeros(n, dtype=float), wp.zeros((n, 5), dtype=float)
    dk.compute_rewards(wp.array(c["seq"], dtype=wp.int32), wp.array(c["frame"], dtype=wp.int32),
                       wp.array(c["kp"], dtype=wp.vec3), wp.array(c["root"], dtype=wp.transform),
                       wp.array(c["obj"], dtype=wp.transform), wp.array(c["D"], dtype=wp.vec3),
                       wp.array(c["C"], dtype=float), f32(c["act"]), f32(c["pact"]), f32(c["qd"]), f32(c["pqd"]), dt,
                       ref, kmap, f32(weights), f32(lambdas), out_t, out_r, out_e, dist_scale=dist_scale,
                       energy_floor=floor, weight_floor=wfloor)
    return out_t.numpy(), out_r.numpy(), out_e.numpy()


@pytest.mark.parametrize("seed,n", [(0, 1), (1, 4)])
def test_rewards_match_oracle(seed, n):
    rng = np.random.default_rng(seed)
    c, ref, kmap = make_case(rng, n=n)
    assert dk.REWARD_TERMS[0] == "hand_keypoints" and len(dk.REWARD_TERMS) == 9
    weights = rng.uniform(0, 1, 9)
    weights[3] = 0.0  # switched-off term: still logged, not summed
    lambdas = rng.uniform(0.1, 20, 9) * np.array([100, 1, 100, 1, 100, 1, 1, 0.1, 1e-4])
    terms, total, errors = run_rewards(c, ref, kmap, weights, lambdas)
    t0, r0, e0 = reward_oracle(c, weights, lambdas, 1 / 30, 0.2, 0.1)
    np.testing.assert_allclose(terms, t0, rtol=2e-4, atol=1e-6)
    np.testing.assert_allclose(total, r0, rtol=2e-4, atol=1e-6)
    np.testing.assert_allclose(errors, e0, rtol=2e-4, atol=2e-6)


@pytest.mark.parametrize("wfloor", [0.3, 1.0])
def test_kinematic_weight_floor_matches_oracle(wfloor):
    """A floor on w(D): the hand terms and energy terms follow w = max(floor, min(1, D / scale));
    near the object (D = 1 mm, w(D) = 0.005) the floor decides the hand terms."""
    rng = np.random.default_rng(7)
    c, ref, kmap = make_case(rng, n=3)
    c["rdist"][:] = 0.001
    ref = dk.ReferenceArrays(**{**ref.__dict__, "surf_dist": wp.array(c["rdist"], dtype=float)})
    weights = np.full(9, 1 / 9)
    lambdas = np.array([400, 4, 400, 4, 100, 2, 2, 0.05, 5e-4], float)
    terms, total, _ = run_rewards(c, ref, kmap, weights, lambdas, wfloor=wfloor)
    t0, r0, _ = reward_oracle(c, weights, lambdas, 1 / 30, 0.2, 0.1, wfloor=wfloor)
    np.testing.assert_allclose(terms, t0, rtol=2e-4, atol=1e-6)
    np.testing.assert_allclose(total, r0, rtol=2e-4, atol=1e-6)
    paper, _, _ = run_rewards(c, ref, kmap, weights, lambdas)  # floor 0: the hand terms nearly free
    # a larger w: the hand terms pay less for the same error, the energy terms (w_E ~ 1/w) more
    assert np.all(terms[:, :2] < paper[:, :2]) and np.all(terms[:, 6:] >= paper[:, 6:])
    if wfloor == 1.0:  # the uniform weight, as a vanishing dist_scale gave it before the floor
        tiny, _, _ = run_rewards(c, ref, kmap, weights, lambdas, dist_scale=1e-9)
        np.testing.assert_allclose(terms, tiny, rtol=1e-6)
    with pytest.raises(dk.KernelArgumentError, match="weight_floor"):
        run_rewards(c, ref, kmap, weights, lambdas, wfloor=1.5)


def test_perfect_tracking_far_from_object():
    """Robot equal to the reference, hand 40 cm from the object: every matching term is 1."""
    rng = np.random.default_rng(5)
    c, _, _ = make_case(rng, n=2, mk=3, mc=2)
    c["frame"][:] = 0
    c["rdist"][:] = 0.4
    for w in range(2):
        s = c["seq"][w]
        c["kp"][w, c["mrobot"]] = c["rkp"][s, 0, c["mref"]]
        c["D"][w, c["mrobot"]] = c["rD"][s, 0, c["mref"]]
        c["C"][w, c["crobot"]] = c["rC"][s, 0, c["cref"]]
        c["obj"][w] = c["robj"][s, 0]
        c["root"][w, 3:] = (Rotation.from_quat(c["rwrist"][s, 0]) * Rotation.from_quat(c["align"])).as_quat()
    c["pact"] = c["act"].copy()
    c["qd"][:] = 0
    c["pqd"][:] = 0
    # rebuild the Warp views after editing the NumPy arrays
    _, ref, kmap = make_case(np.random.default_rng(5), n=2)
    ref = dk.ReferenceArrays(**{**ref.__dict__, "surf_dist": wp.array(c["rdist"], dtype=float)})
    terms, total, errors = run_rewards(c, ref, kmap, np.ones(9), np.full(9, 10.0))
    np.testing.assert_allclose(terms, 1.0, atol=2e-3)   # float32 acos near 1 gives ~1e-3 rad
    np.testing.assert_allclose(total, 9.0, atol=2e-2)
    np.testing.assert_allclose(errors[:, [0, 1, 3, 4]], 0.0, atol=1e-6)


def test_rewards_reject_wrong_term_count():
    rng = np.random.default_rng(2)
    c, ref, kmap = make_case(rng, n=2)
    with pytest.raises(dk.KernelArgumentError, match="weights"):
        run_rewards(c, ref, kmap, np.ones(8), np.ones(9))


def test_reward_d_term_compares_the_mapped_keypoints_only():
    """D at further points (every hand body's joint) feeds the observation, not the reward: the
    D term compares the mapping's pairs, where D_hat exists (the paper's M(D_hat) - M(D))."""
    rng = np.random.default_rng(5)
    c, ref, kmap = make_case(rng, n=3, kr=4, p=9)
    weights, lambdas = rng.uniform(0.1, 1, 9), rng.uniform(1, 50, 9)
    terms, total, errors = run_rewards(c, ref, kmap, weights, lambdas)
    t0, r0, e0 = reward_oracle(c, weights, lambdas, 1 / 30, 0.2, 0.1)
    np.testing.assert_allclose(terms, t0, rtol=2e-4, atol=1e-6)
    np.testing.assert_allclose(errors, e0, rtol=2e-4, atol=2e-6)
    c["D"][:, 4:] += 1.0  # the extra points move: nothing changes
    t1, r1, e1 = run_rewards(c, ref, kmap, weights, lambdas)
    np.testing.assert_array_equal(t1, terms)
    np.testing.assert_array_equal(e1, errors)
    c["D"][:, c["mrobot"][0]] += 0.05  # a mapped point moves: the D term and error change
    t2, _, e2 = run_rewards(c, ref, kmap, weights, lambdas)
    d = dk.REWARD_TERMS.index("surface_vectors")
    assert not np.allclose(t2[:, d], terms[:, d]) and not np.allclose(e2[:, 3], errors[:, 3])
    c["D"] = c["D"][:, :3]
    with pytest.raises(dk.KernelArgumentError, match="surf_vec: 3 points, fewer than the 4 keypoints"):
        run_rewards(c, ref, kmap, weights, lambdas)
