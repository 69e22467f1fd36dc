"""A PointNet++ point-cloud encoder in plain torch (no compiled extension): farthest-point
sampling, ball query, set-abstraction layers (shared MLP + max pool) and a global feature.

Clouds are batched with a fixed slot count N and a validity mask (B, N) bool: a False slot is
an empty one (a camera that saw little) and is never sampled, grouped or pooled. An all-empty
cloud yields a learned empty feature, never NaN. Coordinates are metres."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

_PICKED = -1.0  # distance given to an already picked point: below every unpicked valid one (>= 0)
_EMPTY = -2.0  # distance given to an empty slot: below everything, so never the argmax


def first_valid_index(mask: torch.Tensor) -> torch.Tensor:
    """Index of the first True slot of each row of mask (B, N) bool, 0 for an all-False row; (B,) int64."""
    n = mask.shape[1]
    ar = torch.arange(n, device=mask.device).expand_as(mask)
    return torch.where(mask, ar, n).amin(1).where(mask.any(1), 0)


def random_valid_index(mask: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
    """A uniformly drawn True slot of each row of mask (B, N) bool (0 for an all-False row); (B,) int64.
    Drawn on the generator's device (CPU by default) and moved to mask's device."""
    gen_device = generator.device if generator is not None else torch.device("cpu")
    u = torch.rand(mask.shape, generator=generator, device=gen_device).to(mask.device)
    return torch.where(mask, u, -1.0).argmax(1)


def squared_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Squared Euclidean distance between a (B, S, 3) and b (B, N, 3) -> (B, S, N), summed as
    (dx^2 + dy^2) + dz^2 one coordinate at a time: exact differences (no |a|^2 - 2ab + |b|^2
    cancellation) without a (B, S, N, 3) intermediate."""
    a_t, b_t = a.transpose(1, 2).contiguous(), b.transpose(1, 2).contiguous()  # (B, 3, .)
    d2 = (a_t[:, 0, :, None] - b_t[:, 0, None, :]) ** 2
    for k in (1, 2):
        d2 = d2 + (a_t[:, k, :, None] - b_t[:, k, None, :]) ** 2
    return d2


@torch.no_grad()
def farthest_point_sample(xyz: torch.Tensor, npoint: int, mask: torch.Tensor | None = None,
                          start: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Farthest-point sampling of npoint slots from xyz (B, N, 3).

    Slot 0 is ``start`` (B,) int64 (default: each cloud's first valid point); every next slot is
    the valid, not yet picked point farthest (squared Euclidean distance) from those picked, ties
    to the lowest index. mask (B, N) bool (default all True): False points are never picked (an
    invalid ``start`` is replaced by the cloud's first valid point).
    A cloud with k < npoint valid points fills slots k.. with its slot-0 index, flagged invalid.

    Returns (idx (B, npoint) int64 into N, valid (B, npoint) bool). Deterministic."""
    b, n, _ = xyz.shape
    if mask is None:
        mask = torch.ones(b, n, dtype=torch.bool, device=xyz.device)
    if start is None:
        start = first_valid_index(mask)
    start = start.to(device=xyz.device, dtype=torch.long)
    # gather, not mask[rows, start]: ONNX exports advanced indexing with a negative-index caveat
    start = torch.where(mask.gather(1, start[:, None])[:, 0], start, first_valid_index(mask))
    xyz = torch.where(mask[..., None], xyz, 0.0)  # an empty slot may hold NaN; keep it out of the sums
    # dist: squared distance to the picked set for an unpicked valid point (>= 0), _PICKED or
    # _EMPTY otherwise; minimum() keeps the negative marks, so the loop needs no branch and no
    # host sync (CUDA-graph capturable), a handful of kernels per pick.
    dist = torch.where(mask, torch.inf, _EMPTY).to(xyz.dtype)
    xyz_t = xyz.transpose(1, 2).contiguous()  # (B, 3, N): the 3-wide sum runs over an outer axis
    picks, bests = [start], [torch.where(mask.gather(1, start[:, None])[:, 0], 0.0, _EMPTY).to(xyz.dtype)]
    current = start[:, None]
    for _ in range(npoint - 1):
        d = ((xyz_t - torch.gather(xyz_t, 2, current[:, None, :].expand(-1, 3, -1))) ** 2).sum(1)
        dist = torch.minimum(dist, d).scatter_(1, current, _PICKED)
        best, current = dist.max(1, keepdim=True)  # the first maximal index, like numpy's argmax
        picks.append(current[:, 0])
        bests.append(best[:, 0])
    idx = torch.stack(picks, 1)
    valid = torch.stack(bests, 1) >= 0
    return torch.where(valid, idx, idx[:, :1]), valid


@torch.no_grad()
def ball_query(xyz: torch.Tensor, centres: torch.Tensor, radius: float, nsample: int,
               mask: torch.Tensor | None = None, centre_mask: torch.Tensor | None = None
               ) -> tuple[torch.Tensor, torch.Tensor]:
    """For each centre (B, S, 3), the first nsample points of xyz (B, N, 3) by index with squared
    distance <= radius**2 (inclusive, so a centre that is itself a point always finds it).
    mask (B, N): False points are never grouped; centre_mask (B, S): a False centre groups nothing.
    Slots past a ball's count repeat its first member (index 0 for an empty ball), flagged invalid.

    Returns (idx (B, S, nsample) int64 into N, valid (B, S, nsample) bool)."""
    n = xyz.shape[1]
    inside = squared_distance(centres, xyz) <= radius * radius  # (B, S, N)
    # out-of-place ands: ONNX has no in-place boolean and (dexplore-export traces this)
    if mask is not None:
        inside = inside & mask[:, None, :]
    if centre_mask is not None:
        inside = inside & centre_mask[:, :, None]
    # The members with the highest scores N - index are the first by index; distinct scores
    # make topk's order exact (float32 holds every integer below 2**24).
    score = torch.where(inside, (n - torch.arange(n, device=xyz.device)).to(torch.float32), 0.0)
    k = min(nsample, n)
    top, idx = score.topk(k, dim=-1, sorted=True)
    valid = top > 0
    idx = torch.where(valid, idx, idx[..., :1].where(valid[..., :1], 0))
    if k < nsample:  # fewer slots than nsample: pad with the first member, invalid
        pad = nsample - k
        idx = torch.cat([idx, idx[..., :1].expand(*idx.shape[:-1], pad)], -1)
        valid = torch.cat([valid, torch.zeros_like(valid[..., :1]).expand(*valid.shape[:-1], pad)], -1)
    return idx, valid


def gather_points(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """x (B, N, C) at idx (B, ...) int64 -> (B, ..., C)."""
    b, c = x.shape[0], x.shape[-1]
    flat = idx.reshape(b, -1)
    return torch.gather(x, 1, flat[..., None].expand(-1, -1, c)).reshape(*idx.shape, c)


def shared_mlp(in_dim: int, widths: Sequence[int]) -> nn.Sequential:
    """Linear + ReLU per width, applied to the last axis (a 1x1 convolution over points)."""
    layers: list[nn.Module] = []
    for w in widths:
        layers += [nn.Linear(in_dim, w), nn.ReLU()]
        in_dim = w
    return nn.Sequential(*layers)


class SetAbstraction(nn.Module):
    """One PointNet++ set-abstraction layer: npoint centroids by farthest-point sampling, a ball
    of nsample neighbours (radius in m) around each, the shared MLP over [offset / radius,
    features] of each neighbour, max-pooled over the ball.

    No mask is needed in the pools: a ball's padded slots repeat its first member, and a centroid
    slot past a short cloud's valid count repeats centroid 0 (its ball and feature too), so a max
    over all slots is the max over the valid ones. A valid centroid is a member of its own ball."""

    def __init__(self, npoint: int, radius: float, nsample: int, in_features: int, widths: Sequence[int]):
        super().__init__()
        self.npoint, self.radius, self.nsample = int(npoint), float(radius), int(nsample)
        self.out_features = int(widths[-1])
        self.mlp = shared_mlp(3 + in_features, widths)

    def forward(self, xyz: torch.Tensor, features: torch.Tensor | None, mask: torch.Tensor,
                start: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """xyz (B, N, 3), features (B, N, C) or None, mask (B, N) bool ->
        (centroids (B, npoint, 3), features (B, npoint, out_features), centroid mask (B, npoint));
        an invalid centroid repeats centroid 0 (features finite, meaningless for an all-empty cloud)."""
        idx, centre_ok = farthest_point_sample(xyz, self.npoint, mask, start)
        centres = gather_points(xyz, idx)
        nbr, _ = ball_query(xyz, centres, self.radius, self.nsample, mask)
        grouped = (gather_points(xyz, nbr) - centres[:, :, None, :]) / self.radius
        if features is not None:
            grouped = torch.cat([grouped, gather_points(features, nbr)], -1)
        return centres, self.mlp(grouped).amax(2), centre_ok


class PointNetEncoder(nn.Module):
    """PointNet++ encoder: set-abstraction layers, then a global layer (the shared MLP over
    [xyz, features] of every valid centroid, max-pooled) and a linear map to out_dim.
    A cloud with no valid point gets the learned ``empty_feature`` instead of the pool.

    points (B, N, 3) m, mask (B, N) bool, point_features (B, N, in_features) or None ->
    (B, out_dim)."""

    def __init__(self, out_dim: int = 256, npoints: Sequence[int] = (128, 32), radii: Sequence[float] = (0.04, 0.08),
                 nsamples: Sequence[int] = (16, 16), mlps: Sequence[Sequence[int]] = ((32, 32, 64), (64, 64, 128)),
                 global_mlp: Sequence[int] = (128, 256), in_features: int = 0):
        super().__init__()
        if not (len(npoints) == len(radii) == len(nsamples) == len(mlps)):
            raise ValueError(f"PointNetEncoder: {len(npoints)} npoints, {len(radii)} radii, {len(nsamples)} nsamples "
                             f"and {len(mlps)} mlps must be as many")
        self.in_features, self.out_dim = int(in_features), int(out_dim)
        layers, c = [], self.in_features
        for npoint, radius, nsample, widths in zip(npoints, radii, nsamples, mlps):
            layers.append(SetAbstraction(npoint, radius, nsample, c, widths))
            c = layers[-1].out_features
        self.layers = nn.ModuleList(layers)
        self.global_mlp = shared_mlp(3 + c, global_mlp)
        self.empty_feature = nn.Parameter(torch.zeros(global_mlp[-1]))
        """Pooled global feature used for a cloud without valid points, shape (global_mlp[-1],)."""
        self.head = nn.Linear(global_mlp[-1], out_dim)

    def forward(self, points: torch.Tensor, mask: torch.Tensor, point_features: torch.Tensor | None = None,
                start: torch.Tensor | None = None) -> torch.Tensor:
        """``start`` (B,) int64: the first layer's first centroid (default each cloud's first valid point)."""
        if points.ndim != 3 or points.shape[-1] != 3 or mask.shape != points.shape[:2]:
            raise ValueError(f"PointNetEncoder: points must be (B, N, 3) and mask (B, N), got "
                             f"{tuple(points.shape)} and {tuple(mask.shape)}")
        if (point_features is None) != (self.in_features == 0):
            raise ValueError(f"PointNetEncoder: built for {self.in_features} per-point features, "
                             f"got {None if point_features is None else point_features.shape[-1]}")
        # An empty slot may hold anything (NaN included): zero it so no arithmetic sees it.
        xyz = torch.where(mask[..., None], points, 0.0)
        feats = None if point_features is None else torch.where(mask[..., None], point_features, 0.0)
        mask = mask.bool()
        for i, layer in enumerate(self.layers):
            xyz, feats, mask = layer(xyz, feats, mask, start if i == 0 else None)
        pooled = self.global_mlp(torch.cat([xyz, feats], -1)).amax(1)  # padded centroids repeat centroid 0
        pooled = torch.where(mask.any(1, keepdim=True), pooled, self.empty_feature.expand_as(pooled))
        return self.head(pooled)
