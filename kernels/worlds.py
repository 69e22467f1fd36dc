"""Per-world bookkeeping of a batched simulation whose worlds share one joint layout: joint
gathers, the divergence guard, and world flags turned into the masks other APIs take.

Joint arrays are world-major flat arrays (``nq`` coordinates / ``nqd`` DoFs per world, as
Newton's ``state.joint_q`` / ``joint_qd`` when every world holds the same articulations).
"""

from __future__ import annotations

import warp as wp

from .checks import check_array, common_device

wp.set_module_options({"enable_backward": False})

__all__ = ["gather_joints", "check_divergence", "world_flags_to_mask", "world_flags_to_global_mask"]


@wp.kernel
def _gather_joints_kernel(
    joint_q: wp.array(dtype=float),
    joint_qd: wp.array(dtype=float),
    nq: int,
    nqd: int,
    index: wp.array(dtype=wp.int32),
    # outputs
    q: wp.array(dtype=float, ndim=2),
    qd: wp.array(dtype=float, ndim=2),
):
    """One thread = (world w, listed joint j): ``q[w, j] = joint_q[w * nq + index[j]]`` and
    ``qd[w, j] = joint_qd[w * nqd + index[j]]`` (1-DoF joints: coordinate index = DoF index)."""
    w, j = wp.tid()
    q[w, j] = joint_q[w * nq + index[j]]
    qd[w, j] = joint_qd[w * nqd + index[j]]


@wp.kernel
def _check_divergence_kernel(
    joint_q: wp.array(dtype=float),
    joint_qd: wp.array(dtype=float),
    default_q: wp.array(dtype=float),
    nq: int,
    nqd: int,
    loose_start: int,
    max_abs_q: float,
    max_abs_qd: float,
    # outputs
    diverged: wp.array(dtype=wp.int32),
    warm_start: wp.array(dtype=float, ndim=2),
):
    """One thread = one world: flag NaN/Inf or |q| > max_abs_q (100 x that for the three
    coordinates from ``loose_start``: wrist hinges may wind) or |qd| > max_abs_qd; a flagged world
    is parked at its default coordinates with zero velocity and zero warm start, so its garbage
    cannot reach shared solver buffers while it waits for its reset. ``diverged`` is sticky."""
    w = wp.tid()
    bad = diverged[w] != 0
    for i in range(nq):
        x = joint_q[w * nq + i]
        bound = max_abs_q
        if i >= loose_start and i < loose_start + 3:
            bound = 100.0 * max_abs_q
        if not wp.isfinite(x) or wp.abs(x) > bound:
            bad = True
    for i in range(nqd):
        v = joint_qd[w * nqd + i]
        if not wp.isfinite(v) or wp.abs(v) > max_abs_qd:
            bad = True
    if bad:
        diverged[w] = 1
        for i in range(nq):
            joint_q[w * nq + i] = default_q[w * nq + i]
        for i in range(nqd):
            joint_qd[w * nqd + i] = 0.0
        for i in range(warm_start.shape[1]):
            warm_start[w, i] = 0.0


@wp.kernel
def _world_flags_to_mask_kernel(
    world_flag: wp.array(dtype=wp.int32),
    item_world: wp.array(dtype=wp.int32),
    # outputs
    mask: wp.array(dtype=wp.bool),
):
    """One thread = one item (e.g. articulation): selected iff it belongs to a world (>= 0) whose flag is nonzero."""
    a = wp.tid()
    w = item_world[a]
    mask[a] = w >= 0 and world_flag[w] != 0


@wp.kernel
def _world_flags_to_global_mask_kernel(
    world_flag: wp.array(dtype=wp.int32),
    # outputs
    mask: wp.array(dtype=wp.bool),
):
    """One thread = one world: ``mask[w] = world_flag[w] != 0``; the extra last entry stays False."""
    w = wp.tid()
    mask[w] = world_flag[w] != 0


def gather_joints(joint_q, joint_qd, nq: int, nqd: int, index, q, qd) -> None:
    """Positions and velocities of listed 1-DoF joints in every world.

    Args:
        joint_q: (N * nq,) float32 coordinates; joint_qd: (N * nqd,) float32 velocities, world-major.
        nq, nqd: coordinates / DoFs per world.
        index: (J,) int32 local coordinate of each joint (equal to its local DoF).
        q: output (N, J) float32 [rad or m]; qd: output (N, J) float32 [rad/s or m/s].
    """
    check_array("q", q, wp.float32, (None, None))
    n, j = q.shape
    dev = common_device(joint_q=joint_q, joint_qd=joint_qd, index=index, q=q, qd=qd)
    check_array("joint_q", joint_q, wp.float32, (n * int(nq),))
    check_array("joint_qd", joint_qd, wp.float32, (n * int(nqd),))
    check_array("index", index, wp.int32, (j,))
    check_array("qd", qd, wp.float32, (n, j))
    if n * j == 0:
        return
    wp.launch(_gather_joints_kernel, dim=(n, j), device=dev, inputs=[joint_q, joint_qd, int(nq), int(nqd), index],
              outputs=[q, qd])


def check_divergence(joint_q, joint_qd, default_q, nq: int, nqd: int, loose_start: int, max_abs_q: float,
                     max_abs_qd: float, diverged, warm_start) -> None:
    """Flag and park diverged worlds (in place on ``joint_q`` / ``joint_qd`` / ``warm_start``).

    Args:
        joint_q: (N * nq,) float32, modified for flagged worlds; joint_qd: (N * nqd,) float32, likewise.
        default_q: (N * nq,) float32 coordinates a flagged world is parked at.
        nq, nqd: coordinates / DoFs per world.
        loose_start: first of three coordinates allowed 100 x ``max_abs_q`` (e.g. the wrist
            hinges, which may wind); a negative value disables it.
        max_abs_q: bound on |q| [m or rad]; max_abs_qd: bound on |qd|.
        diverged: (N,) int32 flags, set to 1 (never cleared here).
        warm_start: (N, V) float32 solver warm start (MuJoCo's ``qacc_warmstart``), zeroed for
            flagged worlds.
    """
    check_array("diverged", diverged, wp.int32, (None,))
    n = diverged.shape[0]
    dev = common_device(joint_q=joint_q, joint_qd=joint_qd, default_q=default_q, diverged=diverged,
                        warm_start=warm_start)
    check_array("joint_q", joint_q, wp.float32, (n * int(nq),))
    check_array("joint_qd", joint_qd, wp.float32, (n * int(nqd),))
    check_array("default_q", default_q, wp.float32, (n * int(nq),))
    check_array("warm_start", warm_start, wp.float32, (n, None))
    wp.launch(_check_divergence_kernel, dim=n, device=dev,
              inputs=[joint_q, joint_qd, default_q, int(nq), int(nqd), int(loose_start), float(max_abs_q),
                      float(max_abs_qd)], outputs=[diverged, warm_start])


def world_flags_to_mask(world_flag, item_world, mask) -> None:
    """Bool mask over items (e.g. Newton articulations, ``model.articulation_world``) from world flags.

    Args:
        world_flag: (N,) int32, nonzero = selected world.
        item_world: (M,) int32 world of each item (-1 = global: never selected).
        mask: output (M,) bool.
    """
    check_array("world_flag", world_flag, wp.int32, (None,))
    check_array("item_world", item_world, wp.int32, (None,))
    dev = common_device(world_flag=world_flag, item_world=item_world, mask=mask)
    check_array("mask", mask, wp.bool, item_world.shape)
    if mask.size:
        wp.launch(_world_flags_to_mask_kernel, dim=mask.shape[0], device=dev, inputs=[world_flag, item_world],
                  outputs=[mask])


def world_flags_to_global_mask(world_flag, mask) -> None:
    """Bool mask of length N + 1 (the last entry, the global world, stays False), as
    ``SolverMuJoCo.reset(world_mask=...)`` takes, from (N,) int32 world flags."""
    check_array("world_flag", world_flag, wp.int32, (None,))
    n = world_flag.shape[0]
    dev = common_device(world_flag=world_flag, mask=mask)
    check_array("mask", mask, wp.bool, (n + 1,))
    wp.launch(_world_flags_to_global_mask_kernel, dim=n, device=dev, inputs=[world_flag], outputs=[mask])
