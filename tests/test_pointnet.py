"""PointNet++ in plain torch: farthest-point sampling and ball query against brute-force NumPy
oracles (masks, too few points, ties, the radius boundary), and the encoder's handling of
empty slots and empty clouds."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dexplore.learn.pointnet import (PointNetEncoder, ball_query, farthest_point_sample, first_valid_index,
                                     random_valid_index)


def fps_oracle(xyz: np.ndarray, npoint: int, mask: np.ndarray, start: int | None) -> tuple[list[int], list[bool]]:
    """One cloud, brute force: each next pick maximises the min distance to all picked so far."""
    valid = np.flatnonzero(mask)
    if valid.size == 0:
        return [0] * npoint, [False] * npoint
    if start is None or not mask[start]:
        start = int(valid[0])
    picked = [start]
    while len(picked) < min(npoint, valid.size):
        best, best_d = -1, -1.0
        for j in valid:  # ascending: a strict > keeps the lowest index on ties
            if j in picked:
                continue
            d = min(float(((xyz[j] - xyz[p]) ** 2).sum()) for p in picked)
            if d > best_d:
                best, best_d = int(j), d
        picked.append(best)
    flags = [True] * len(picked) + [False] * (npoint - len(picked))
    return picked + [start] * (npoint - len(picked)), flags


def ball_oracle(xyz, centres, radius, nsample, mask, centre_mask):
    """One cloud, brute force: members in index order, padded with the first (0 when none)."""
    s = centres.shape[0]
    idx = np.zeros((s, nsample), np.int64)
    ok = np.zeros((s, nsample), bool)
    for i in range(s):
        members = [j for j in range(xyz.shape[0])
                   if centre_mask[i] and mask[j] and ((xyz[j] - centres[i]) ** 2).sum() <= radius * radius]
        members = members[:nsample]
        first = members[0] if members else 0
        idx[i] = members + [first] * (nsample - len(members))
        ok[i, :len(members)] = True
    return idx, ok


def random_clouds(seed: int, b: int = 4, n: int = 48):
    g = np.random.default_rng(seed)
    xyz = g.uniform(-0.1, 0.1, (b, n, 3)).astype(np.float32)
    mask = np.ones((b, n), bool)
    mask[1] = g.random(n) < 0.5  # about half empty
    mask[2] = False
    mask[2, g.choice(n, 5, replace=False)] = True  # fewer valid points than centroids
    mask[3] = False  # all empty
    return xyz, mask


@pytest.mark.parametrize("given_start", [False, True])
def test_fps_matches_the_oracle_with_masks_and_short_clouds(given_start):
    xyz, mask = random_clouds(0)
    npoint = 12
    start = np.array([7, 3, 11, 0]) if given_start else None
    idx, valid = farthest_point_sample(torch.from_numpy(xyz), npoint, torch.from_numpy(mask),
                                       None if start is None else torch.from_numpy(start))
    assert idx.shape == valid.shape == (4, npoint) and idx.dtype == torch.long
    for b in range(4):
        ref_idx, ref_ok = fps_oracle(xyz[b], npoint, mask[b], None if start is None else int(start[b]))
        assert idx[b].tolist() == ref_idx, b
        assert valid[b].tolist() == ref_ok, b
        assert mask[b][idx[b][valid[b]].numpy()].all()  # never an empty slot
        assert len(set(idx[b][valid[b]].tolist())) == int(valid[b].sum())  # no point twice
    assert valid[2].sum() == 5 and not valid[3].any()


def test_fps_hand_worked_line_with_a_tie():
    # x = 0, 1, 2, 3, 10 from index 0: 10 (d 100), then 3 (d 9 to {0, 10}), then 1 and 2 tie
    # at d 1 to {0, 3, 10}: the lower index (1) first, then 2.
    xyz = torch.tensor([[[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [10, 0, 0]]])
    idx, valid = farthest_point_sample(xyz, 5)
    assert idx.tolist() == [[0, 4, 3, 1, 2]] and valid.all()
    # duplicates of a picked point are still picked once each, and never the same index twice
    dup = torch.zeros(1, 4, 3)
    idx, valid = farthest_point_sample(dup, 6)
    assert idx.tolist() == [[0, 1, 2, 3, 0, 0]] and valid.tolist() == [[True] * 4 + [False] * 2]


def test_fps_start_rules_and_generator_determinism():
    mask = torch.tensor([[False, False, True, True], [False, False, False, False], [True, True, True, True]])
    assert first_valid_index(mask).tolist() == [2, 0, 0]
    xyz = torch.randn(3, 4, 3, generator=torch.Generator().manual_seed(1))
    # an empty start slot is replaced by the first valid point
    idx, _ = farthest_point_sample(xyz, 2, mask, start=torch.tensor([0, 0, 3]))
    assert idx[0, 0] == 2 and idx[2, 0] == 3
    draws = [random_valid_index(mask, torch.Generator().manual_seed(5)) for _ in range(2)]
    assert torch.equal(draws[0], draws[1]) and mask[0, draws[0][0]] and draws[0][1] == 0
    seen = {int(random_valid_index(mask, torch.Generator().manual_seed(s))[2]) for s in range(40)}
    assert seen == {0, 1, 2, 3}  # uniform over the valid slots, not a constant


def test_ball_query_matches_the_oracle():
    xyz, mask = random_clouds(1)
    g = np.random.default_rng(2)
    centres = xyz[:, :10].copy()
    centres[:, 5:] = g.uniform(-0.1, 0.1, (4, 5, 3))  # some centres not on a point
    centre_mask = np.ones((4, 10), bool)
    centre_mask[0, 3] = False
    for radius, nsample in [(0.05, 6), (0.08, 16), (0.02, 3)]:
        idx, ok = ball_query(torch.from_numpy(xyz), torch.from_numpy(centres), radius, nsample,
                             torch.from_numpy(mask), torch.from_numpy(centre_mask))
        assert idx.shape == ok.shape == (4, 10, nsample)
        for b in range(4):
            ref_idx, ref_ok = ball_oracle(xyz[b], centres[b], np.float32(radius), nsample, mask[b], centre_mask[b])
            np.testing.assert_array_equal(idx[b].numpy(), ref_idx)
            np.testing.assert_array_equal(ok[b].numpy(), ref_ok)
        assert not ok[3].any() and not ok[0, 3].any()
        grouped = idx[ok]
        batch_of = torch.arange(4)[:, None, None].expand_as(idx)[ok]
        assert torch.from_numpy(mask)[batch_of, grouped].all()  # never an empty slot


def test_ball_query_radius_boundary_and_padding():
    r = 0.25
    edge = np.nextafter(np.float32(r), np.float32(1.0))  # the next float32 past r
    xyz = torch.tensor([[[0.0, 0, 0], [r, 0, 0], [0, -r, 0], [float(edge), 0, 0], [0, 0, 0]]])
    centre = torch.zeros(1, 1, 3)
    idx, ok = ball_query(xyz, centre, r, 8)
    # distance exactly r (0.0625 exact in float32) is inside, one ulp past r is not
    assert idx[0, 0, :4].tolist() == [0, 1, 2, 4] and ok[0, 0].tolist() == [True] * 4 + [False] * 4
    assert idx[0, 0, 4:].tolist() == [0] * 4  # padding repeats the first member
    idx, ok = ball_query(xyz, centre, 0.0, 2)  # radius 0: only coincident points
    assert idx.tolist() == [[[0, 4]]] and ok.all()
    idx, ok = ball_query(xyz, centre, r, 3, mask=torch.tensor([[False, True, True, True, True]]))
    assert idx.tolist() == [[[1, 2, 4]]] and ok.all()  # first nsample by index, masked 0 skipped
    far = torch.full((1, 1, 3), 5.0)
    idx, ok = ball_query(xyz, far, r, 3)
    assert idx.tolist() == [[[0, 0, 0]]] and not ok.any()  # an empty ball


def small_encoder(in_features: int = 0) -> PointNetEncoder:
    torch.manual_seed(0)
    return PointNetEncoder(out_dim=16, npoints=(8, 4), radii=(0.04, 0.08), nsamples=(6, 4),
                           mlps=((8, 16), (16, 24)), global_mlp=(32,), in_features=in_features)


def test_encoder_never_reads_empty_slots_and_handles_empty_clouds():
    enc = small_encoder()
    xyz, mask = random_clouds(3, n=32)
    pts, m = torch.from_numpy(xyz), torch.from_numpy(mask)
    out = enc(pts, m)
    assert out.shape == (4, 16) and torch.isfinite(out).all()
    poisoned = pts.clone()
    poisoned[~m] = torch.nan  # an empty slot's contents must not matter
    torch.testing.assert_close(enc(poisoned, m), out, rtol=0, atol=0)
    moved = pts.clone()
    moved[1, m[1]] += 0.01  # moving the valid points does matter
    assert not torch.allclose(enc(moved, m)[1], out[1])
    # the all-empty cloud gets the learned empty feature through the head
    torch.testing.assert_close(out[3], enc.head(enc.empty_feature))
    out.sum().backward()
    assert enc.empty_feature.grad is not None and enc.empty_feature.grad.abs().sum() > 0


def test_encoder_point_features_and_shape_errors():
    enc = small_encoder(in_features=2)
    xyz, mask = random_clouds(4, n=32)
    pts, m = torch.from_numpy(xyz), torch.from_numpy(mask)
    feats = torch.zeros(4, 32, 2)
    base = enc(pts, m, feats)
    feats[0, m[0]] = 1.0
    changed = enc(pts, m, feats)
    assert not torch.allclose(changed[0], base[0]) and torch.equal(changed[1:], base[1:])
    with pytest.raises(ValueError, match="per-point features"):
        enc(pts, m)
    with pytest.raises(ValueError, match=r"\(B, N, 3\)"):
        enc(pts[..., :2], m, feats)


def test_encoder_is_per_cloud_and_ignores_where_the_empty_slots_are():
    enc = small_encoder()
    xyz, mask = random_clouds(5, n=32)
    pts, m = torch.from_numpy(xyz), torch.from_numpy(mask)
    batched = enc(pts, m)
    for b in range(4):  # each cloud alone gives its row of the batch
        torch.testing.assert_close(enc(pts[b:b + 1], m[b:b + 1])[0], batched[b], rtol=1e-5, atol=1e-6)
    # the valid points of cloud 1 packed at the front of a shorter cloud, order kept: the same
    # picks, the same balls, the same feature
    keep = m[1]
    k = int(keep.sum())
    packed = torch.zeros(1, k + 4, 3)
    packed[0, :k] = pts[1, keep]
    packed_mask = torch.arange(k + 4)[None] < k
    torch.testing.assert_close(enc(packed, packed_mask)[0], batched[1], rtol=1e-5, atol=1e-6)
