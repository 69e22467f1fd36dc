"""Observation assembly against a NumPy oracle built from the documented layout."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp
from scipy.spatial.transform import Rotation

import dexplore_kernels as dk
from test_kernels_rewards import make_case

wp.config.log_level = wp.LOG_WARNING


def rot6(R):
    m = R.as_matrix()
    return np.concatenate([m[..., :, 0], m[..., :, 1]], -1)


def oracle(c, root_vel, obj_vel, jq, horizons, heading_only):
    n = c["seq"].shape[0]
    rows = []
    for w in range(n):
        t, q = c["root"][w, :3], Rotation.from_quat(c["root"][w, 3:])
        if heading_only:
            fwd = q.apply([1.0, 0, 0])
            r = Rotation.from_euler("z", np.arctan2(fwd[1], fwd[0]))
        else:
            r = q
        inv = r.inv()
        po, qo = c["obj"][w, :3], Rotation.from_quat(c["obj"][w, 3:])
        parts = [jq[w], c["qd"][w], c["pact"][w], inv.apply(c["kp"][w] - t).ravel(), [t[2]],
                 inv.apply([0, 0, -1.0]), inv.apply(root_vel[w, :3]), inv.apply(root_vel[w, 3:]),
                 inv.apply(po - t), rot6(inv * qo), inv.apply(obj_vel[w, :3]), inv.apply(obj_vel[w, 3:]),
                 inv.apply(c["D"][w]).ravel(), c["C"][w]]
        s = c["seq"][w]
        for k in horizons:
            f = min(max(c["frame"][w] + k, 0), c["length"][s] - 1)
            target = Rotation.from_quat(c["rwrist"][s, f]) * Rotation.from_quat(c["align"])
            ph, qh = c["robj"][s, f, :3], Rotation.from_quat(c["robj"][s, f, 3:])
            parts += [inv.apply(c["rkp"][s, f, c["mref"]] - c["kp"][w, c["mrobot"]]).ravel(),
                      rot6(inv * target * q.inv() * r), inv.apply(ph - po), rot6(inv * qh * qo.inv() * r),
                      inv.apply(c["rD"][s, f, c["mref"]] - c["D"][w, c["mrobot"]]).ravel(),
                      c["rC"][s, f, c["cref"]] - c["C"][w, c["crobot"]],
                      inv.apply(c["rkp"][s, f] - t).ravel(), rot6(inv * target), inv.apply(ph - t), rot6(inv * qh),
                      [c["manip"][s, f]]]
        rows.append(np.concatenate([np.ravel(p) for p in parts]))
    return np.stack(rows)


@pytest.mark.parametrize("heading_only", [False, True])
def test_observations_match_oracle(heading_only):
    rng = np.random.default_rng(11 + heading_only)
    # D at P = Kr + 3 points: the keypoints, then three more (hand body joints)
    n, dq, a, kr, b, mk, mc, kh, p = 3, 5, 4, 4, 3, 3, 2, 5, 7
    c, ref, kmap = make_case(rng, n=n, kh=kh, kr=kr, b=b, mk=mk, mc=mc, a=a, dq=dq, p=p)
    horizons = (1, 2, 4, 8)
    jq = rng.normal(size=(n, dq))
    root_vel, obj_vel = rng.normal(size=(n, 6)), rng.normal(size=(n, 6))
    layout = dk.observation_layout(dq, a, kr, b, mk, mc, kh, horizons, surface_point_count=p)
    dim = dk.obs_dim(dq, a, kr, b, mk, mc, kh, horizons, surface_point_count=p)
    assert ("surf_vec", 3 * p) in [(e[0], e[2]) for e in layout]
    assert dim == dk.obs_dim(dq, a, kr, b, mk, mc, kh, horizons, surface_point_count=kr) + 3 * (p - kr)
    assert [e[0] for e in layout][:3] == ["joint_pos", "joint_vel", "prev_action"]
    assert all(s0 + z0 == s1 for (_, s0, z0), (_, s1, _) in zip(layout, layout[1:]))
    obs = wp.full((n, dim), np.nan, dtype=float)
    f32 = lambda x: wp.array(np.asarray(x, np.float32), dtype=float)
    dk.build_observations(f32(jq), f32(c["qd"]), f32(c["pact"]), wp.array(c["kp"], dtype=wp.vec3),
                          wp.array(c["root"], dtype=wp.transform), wp.array(root_vel, dtype=wp.spatial_vector),
                          wp.array(c["obj"], dtype=wp.transform), wp.array(obj_vel, dtype=wp.spatial_vector),
                          wp.array(c["D"], dtype=wp.vec3), wp.array(c["C"], dtype=float),
                          wp.array(c["seq"], dtype=wp.int32), wp.array(c["frame"], dtype=wp.int32), ref, kmap,
                          wp.array(horizons, dtype=wp.int32), obs, heading_only=heading_only)
    got = obs.numpy()
    want = oracle(c, root_vel, obj_vel, jq, horizons, heading_only)
    assert want.shape == (n, dim)
    assert np.isfinite(got).all()       # every slot written
    for name, start, size in layout:
        np.testing.assert_allclose(got[:, start:start + size], want[:, start:start + size], atol=2e-5,
                                   err_msg=name)


def test_observation_layout_rejects_bad_counts():
    with pytest.raises(dk.KernelArgumentError):
        dk.observation_layout(1, 1, 1, 1, 1, 1, 1, (), surface_point_count=1)
    with pytest.raises(dk.KernelArgumentError, match="surface_point_count 1 < keypoint_count 2"):
        dk.observation_layout(1, 1, 2, 1, 1, 1, 1, (1,), surface_point_count=1)
