"""Fixed-size point clouds per world: compaction of labelled candidates and farthest-point sampling.

World w has M candidate slots (one per pixel), of which those with a non-zero label are valid
(``m`` of them). The output holds N slots:

- ``m <= N``: every valid candidate, in slot order, then empty slots (point 0, label 0);
  ``count = m`` (0 for a world that sees neither object nor hand).
- ``m > N``: farthest-point sampling over the valid candidates. The first pick is the valid
  candidate number ``start[w] % m`` (in slot order); each next pick is the candidate with the
  largest squared distance to the picks so far (the lowest index among ties); ``count = N``.

One thread per world runs the O(N m) loop; the candidates are compacted in place first, so the
loop visits only the valid ones (for a 64 x 64 image the object and hand cover a few hundred
pixels). Nothing is allocated: the caller passes a (W, M) float scratch row for the running
distances.
"""

from __future__ import annotations

import warp as wp

from .checks import check_array, common_device

wp.set_module_options({"enable_backward": False})

__all__ = ["farthest_points"]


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
    """One thread = one world (module docstring)."""
    w = wp.tid()
    n_cand = cand_points.shape[1]
    n_out = points.shape[1]
    m = int(0)
    for i in range(n_cand):  # compact in place: m <= i, so no unread slot is overwritten
        lab = cand_label[w, i]
        if lab != 0:
            cand_points[w, m] = cand_points[w, i]
            cand_label[w, m] = lab
            m += 1
    if m <= n_out:
        for k in range(n_out):
            if k < m:
                points[w, k] = cand_points[w, k]
                label[w, k] = cand_label[w, k]
            else:
                points[w, k] = wp.vec3(0.0)
                label[w, k] = 0
        count[w] = m
        return
    for j in range(m):
        dist[w, j] = 3.0e38
    cur = start[w] % m
    if cur < 0:
        cur += m
    for k in range(n_out):
        p = cand_points[w, cur]
        points[w, k] = p
        label[w, k] = cand_label[w, cur]
        if k + 1 < n_out:
            best = float(-1.0)
            best_j = int(0)
            for j in range(m):
                dj = wp.min(dist[w, j], wp.length_sq(cand_points[w, j] - p))
                dist[w, j] = dj
                if dj > best:
                    best = dj
                    best_j = j
            cur = best_j
    count[w] = n_out


def farthest_points(cand_points: wp.array, cand_label: wp.array, start: wp.array, dist: wp.array,
                    points: wp.array, label: wp.array, count: wp.array) -> None:
    """Reduce each world's labelled candidates to N points (module docstring).

    Args:
        cand_points: (W, M) vec3 candidates [m]; compacted in place (valid ones first).
        cand_label: (W, M) int32, 0 = not a candidate; compacted in place with the points.
        start: (W,) int32 index (among the valid candidates, modulo their count) of the first pick.
        dist: (W, M) float32 scratch.
        points: (W, N) vec3 output points; label: (W, N) int32 their labels (0 = empty slot);
        count: (W,) int32 filled slots, min(m, N).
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
    wp.launch(farthest_points_kernel, dim=n, inputs=[cand_points, cand_label, start, dist],
              outputs=[points, label, count], device=dev)
