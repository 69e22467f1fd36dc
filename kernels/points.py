"""Fixed-size point clouds per world: compaction of labelled candidates and farthest-point sampling,
and the change into the observations' root frame.

World w has M candidate slots (one per pixel), of which those with a non-zero label are valid
(``m`` of them). The output holds N slots:

- ``m <= N``: every valid candidate, in slot order, then empty slots (point 0, label 0);
  ``count = m`` (0 for a world that sees neither object nor hand).
- ``m > N``: farthest-point sampling over the valid candidates. The first pick is the valid
  candidate number ``start[w] % m`` (in slot order); each next pick is the candidate with the
  largest squared distance to the picks so far (the lowest index among ties); ``count = N``.

One block of lanes per world (`wp.launch_tiled`): the candidates are compacted in place first
(a block prefix sum per chunk of slots), so the O(N m) loop visits only the valid ones, split
over the lanes, with two block reductions per pick (the largest distance, then the lowest slot
holding it, so ties resolve as in a sequential loop). A single thread per world would run
N m steps in a row (about 3e5 for 600 visible pixels and N = 512), which is long next to a
control step on a GPU and would dominate a batch-1 student step. Nothing is allocated: the
caller passes a (W, M) float scratch row for the running distances.
"""

from __future__ import annotations

import warp as wp

from .checks import check_array, common_device
from .frames import canonical_rotation

wp.set_module_options({"enable_backward": False})

__all__ = ["farthest_points", "points_to_root"]


@wp.kernel
def farthest_points_kernel(
    cand_points: wp.array(dtype=wp.vec3, ndim=2),
    cand_label: wp.array(dtype=wp.int32, ndim=2),
    start: wp.array(dtype=wp.int32),
    dist: wp.array(dtype=float, ndim=2),
    # outputs
    points: wp.array(dtype=wp.vec3, ndim=2),
    label: wp.array(dtype=wp.int32, ndim=2),
    count: wp.array(dtype=wp.int32),
):
    """One block = one world, its lanes splitting the candidates (module docstring). Every
    branch below depends on block-uniform values only, so all lanes reach every tile op."""
    w, lane = wp.tid()
    nb = wp.block_dim()
    n_cand = cand_points.shape[1]
    n_out = points.shape[1]
    # in-place compaction, nb slots at a time: a chunk is read before the prefix sum and
    # written below its own end, so no slot is overwritten before it is read
    m = int(0)
    c0 = int(0)
    while c0 < n_cand:
        i = c0 + lane
        lab = int(0)
        p = wp.vec3(0.0)
        if i < n_cand:
            lab = cand_label[w, i]
            p = cand_points[w, i]
        flag = wp.where(lab != 0, 1, 0)
        flags = wp.tile(flag)
        pos = wp.tile_extract(wp.tile_scan_exclusive(flags), lane)
        total = wp.tile_extract(wp.tile_sum(flags), 0)
        if flag != 0:
            cand_points[w, m + pos] = p
            cand_label[w, m + pos] = lab
        m += total
        c0 += nb
    for i in range(m + lane, n_cand, nb):  # the tail is no candidate: a second call sees the same set
        cand_label[w, i] = 0
    # a block-wide reduction synchronizes the lanes: the compacted slots are visible to all after it
    m = wp.tile_extract(wp.tile_max(wp.tile(m)), 0)
    if m <= n_out:
        for k in range(lane, n_out, nb):
            if k < m:
                points[w, k] = cand_points[w, k]
                label[w, k] = cand_label[w, k]
            else:
                points[w, k] = wp.vec3(0.0)
                label[w, k] = 0
        if lane == 0:
            count[w] = m
        return
    for j in range(lane, m, nb):  # lane l owns the running distances of slots l, l + nb, ...
        dist[w, j] = 3.0e38
    cur = start[w] % m
    if cur < 0:
        cur += m
    for k in range(n_out):
        p = cand_points[w, cur]
        if lane == 0:
            points[w, k] = p
            label[w, k] = cand_label[w, cur]
        if k + 1 < n_out:
            best = float(-1.0)
            best_j = int(n_cand)
            for j in range(lane, m, nb):
                dj = wp.min(dist[w, j], wp.length_sq(cand_points[w, j] - p))
                dist[w, j] = dj
                if dj > best:  # strict: the lowest slot among a lane's ties
                    best = dj
                    best_j = j
            # the largest distance, then the lowest slot holding it (the oracle's tie rule)
            top = wp.tile_extract(wp.tile_max(wp.tile(best)), 0)
            cur = wp.tile_extract(wp.tile_min(wp.tile(wp.where(best == top, best_j, n_cand))), 0)
    if lane == 0:
        count[w] = n_out


def farthest_points(cand_points: wp.array, cand_label: wp.array, start: wp.array, dist: wp.array,
                    points: wp.array, label: wp.array, count: wp.array, block_dim: int = 128) -> None:
    """Reduce each world's labelled candidates to N points (module docstring).

    Args:
        cand_points: (W, M) vec3 candidates [m]; compacted in place (valid ones first).
        cand_label: (W, M) int32, 0 = not a candidate; compacted in place with the points (the
            slots after the valid ones set to 0), so a repeated call gives the same output.
        start: (W,) int32 index (among the valid candidates, modulo their count) of the first pick.
        dist: (W, M) float32 scratch.
        points: (W, N) vec3 output points; label: (W, N) int32 their labels (0 = empty slot);
        count: (W,) int32 filled slots, min(m, N).
        block_dim: lanes per world on CUDA (Warp runs tile kernels with one lane on the CPU).
    """
    check_array("cand_points", cand_points, wp.vec3, (None, None))
    n, m = cand_points.shape
    check_array("cand_label", cand_label, wp.int32, (n, m))
    check_array("start", start, wp.int32, (n,))
    check_array("dist", dist, wp.float32, (n, m))
    check_array("points", points, wp.vec3, (n, None))
    check_array("label", label, wp.int32, (n, points.shape[1]))
    check_array("count", count, wp.int32, (n,))
    dev = common_device(cand_points=cand_points, cand_label=cand_label, start=start, dist=dist, points=points,
                        label=label, count=count)
    wp.launch_tiled(farthest_points_kernel, dim=[n], inputs=[cand_points, cand_label, start, dist],
                    outputs=[points, label, count], block_dim=int(block_dim), device=dev)


@wp.kernel
def points_to_root_kernel(
    points_world: wp.array(dtype=wp.vec3, ndim=2),
    label: wp.array(dtype=wp.int32, ndim=2),
    root_pose: wp.array(dtype=wp.transform),
    heading_only: int,
    # outputs
    points_root: wp.array(dtype=wp.vec3, ndim=2),
):
    """One thread = one slot: a filled slot into the root frame, an empty one stays 0."""
    w, k = wp.tid()
    if label[w, k] == 0:
        points_root[w, k] = wp.vec3(0.0)
        return
    X = root_pose[w]
    q = canonical_rotation(wp.transform_get_rotation(X), heading_only)
    points_root[w, k] = wp.quat_rotate_inv(q, points_world[w, k] - wp.transform_get_translation(X))


def points_to_root(points_world: wp.array, label: wp.array, root_pose: wp.array, heading_only: bool,
                   points_root: wp.array) -> None:
    """Points [m] into the observations' root frame (`frames.canonical_rotation`: origin at the
    robot root, rotated by the root's rotation, or its heading with ``heading_only``).

    Args:
        points_world: (W, N) vec3 world frame.  label: (W, N) int32, 0 = empty slot (written as 0).
        root_pose: (W,) transform root -> world.  points_root: (W, N) vec3 output.
    """
    check_array("points_world", points_world, wp.vec3, (None, None))
    n, k = points_world.shape
    check_array("label", label, wp.int32, (n, k))
    check_array("root_pose", root_pose, wp.transform, (n,))
    check_array("points_root", points_root, wp.vec3, (n, k))
    dev = common_device(points_world=points_world, label=label, root_pose=root_pose, points_root=points_root)
    wp.launch(points_to_root_kernel, dim=(n, k), inputs=[points_world, label, root_pose, int(bool(heading_only))],
              outputs=[points_root], device=dev)
