"""The vision student's observation: proprioception with a short history, the keypoints mapped to
their nearest cloud points, the point mask, sparse goals gathered from the teacher's row, and the
per-episode goal mask.

``student_layout`` gives the (name, start, size) blocks of the proprioception row:

    h0/wrist_pos (3, world [m]), h0/wrist_rot (6, 6D encoding), h0/joint_pos (Dq), then the same
    three blocks for the H previous control steps (h1 = one step ago, ...), prev_action (A),
    onset (1, the reference's manipulation flag at the current frame), cloud_empty (1, no valid
    cloud point), keypoint_cloud (Kr*3, each robot keypoint's vector to its nearest valid cloud
    point [m, world]; zero when the cloud is empty).

A world flagged in ``reset`` fills every history slot with its current state (no step before
its episode started).
"""

from __future__ import annotations

import warp as wp

from .checks import KernelArgumentError, check_array, common_device
from .frames import canonical_rotation
from .quat import rot6d_col0, rot6d_col1

wp.set_module_options({"enable_backward": False})

__all__ = ["POINTS_FRAMES", "STUDENT_OBS_VERSION", "student_layout", "student_proprio", "gather_columns",
           "draw_goal_mask"]

POINTS_FRAMES = ("world", "root", "heading")
"""The frames a student's cloud can be in (module docstring), in the kernel's code order."""

STUDENT_OBS_VERSION = 2
"""Version of what the proprioception row means (its blocks, their frames and units). Student
checkpoints and exports record it; one of another version is refused, since its weights were
fit to inputs of another meaning; one without it counts as version 1 (`docs/distillation.md`
lists what each version means)."""


def student_layout(dof_count: int, action_count: int, keypoint_count: int, history: int) -> list[tuple[str, int, int]]:
    """``[(name, start, size), ...]`` of the proprioception row (module docstring)."""
    if min(dof_count, action_count, keypoint_count, history) < 0:
        raise KernelArgumentError(f"student_layout: counts must be >= 0, got {(dof_count, action_count, keypoint_count, history)}")
    blocks = []
    for h in range(history + 1):
        blocks += [(f"h{h}/wrist_pos", 3), (f"h{h}/wrist_rot", 6), (f"h{h}/joint_pos", dof_count)]
    blocks += [("prev_action", action_count), ("onset", 1), ("cloud_empty", 1), ("keypoint_cloud", 3 * keypoint_count)]
    out, o = [], 0
    for name, size in blocks:
        out.append((name, o, size))
        o += size
    return out


@wp.kernel
def _proprio_kernel(
    wrist_pose: wp.array(dtype=wp.transform),
    joint_q: wp.array(dtype=float, ndim=2),
    prev_action: wp.array(dtype=float, ndim=2),
    manip: wp.array(dtype=wp.int32, ndim=2),
    seq: wp.array(dtype=wp.int32),
    frame: wp.array(dtype=wp.int32),
    valid_count: wp.array(dtype=wp.int32),
    reset: wp.array(dtype=wp.int32),
    advance: int,
    history_len: int,
    # outputs
    proprio: wp.array(dtype=float, ndim=2),
):
    """One thread = one world: shift the history (``advance``), write the current state into slot 0
    (every slot for a reset world), then the action, onset and empty-cloud entries."""
    w = wp.tid()
    dq = joint_q.shape[1]
    slot = 9 + dq
    if advance != 0 and reset[w] == 0:
        for hh in range(history_len):
            h = history_len - hh  # oldest first, so nothing is overwritten before it is read
            for i in range(slot):
                proprio[w, h * slot + i] = proprio[w, (h - 1) * slot + i]
    X = wrist_pose[w]
    p = wp.transform_get_translation(X)
    q = wp.transform_get_rotation(X)
    c0 = rot6d_col0(q)
    c1 = rot6d_col1(q)
    first = int(0)
    last = int(0)
    if reset[w] != 0:
        last = history_len
    for h in range(first, last + 1):
        o = h * slot
        for i in range(3):
            proprio[w, o + i] = p[i]
            proprio[w, o + 3 + i] = c0[i]
            proprio[w, o + 6 + i] = c1[i]
        for j in range(dq):
            proprio[w, o + 9 + j] = joint_q[w, j]
    o = (history_len + 1) * slot
    for j in range(prev_action.shape[1]):
        proprio[w, o + j] = prev_action[w, j]
    o += prev_action.shape[1]
    s = seq[w]
    f = wp.clamp(frame[w], 0, manip.shape[1] - 1)
    proprio[w, o] = float(manip[s, f])
    empty = float(0.0)
    if valid_count[w] <= 0:
        empty = 1.0
    proprio[w, o + 1] = empty


@wp.kernel
def _nearest_kernel(
    keypoints: wp.array(dtype=wp.vec3, ndim=2),
    points: wp.array(dtype=wp.vec3, ndim=2),
    label: wp.array(dtype=wp.int32, ndim=2),
    root_pose: wp.array(dtype=wp.transform),
    frame_code: int,
    offset: int,
    # outputs
    proprio: wp.array(dtype=float, ndim=2),
    point_mask: wp.array(dtype=wp.bool, ndim=2),
):
    """One thread = (world w, keypoint k): keypoint k (world) moved into the cloud's frame
    (``frame_code``: index into POINTS_FRAMES), then its vector to the nearest point with a
    nonzero label (ties: the lowest index), or zero; thread k = 0 also writes the point mask."""
    w, k = wp.tid()
    x = keypoints[w, k]
    if frame_code != 0:
        X = root_pose[w]
        q = canonical_rotation(wp.transform_get_rotation(X), wp.where(frame_code == 2, 1, 0))
        x = wp.quat_rotate_inv(q, x - wp.transform_get_translation(X))
    best = float(1.0e30)
    v = wp.vec3(0.0, 0.0, 0.0)
    for i in range(points.shape[1]):
        if label[w, i] != 0:
            d = points[w, i] - x
            dd = wp.dot(d, d)
            if dd < best:
                best = dd
                v = d
        if k == 0:
            point_mask[w, i] = label[w, i] != 0
    o = offset + 3 * k
    proprio[w, o] = v[0]
    proprio[w, o + 1] = v[1]
    proprio[w, o + 2] = v[2]


def student_proprio(wrist_pose, joint_q, prev_action, keypoints, points, label, valid_count, manip, seq, frame,
                    reset, history: int, proprio, point_mask, points_frame: str, advance: bool = True) -> None:
    """Write the proprioception rows and the point mask of N worlds (two launches, no allocation).

    Args:
        wrist_pose: (N,) transform, the robot root -> world [m]; the pose the cloud was moved
            into ``points_frame`` with. joint_q: (N, Dq) float32 [rad];
        prev_action: (N, A) float32; keypoints: (N, Kr) vec3 [m, world frame].
        points: (N, P) vec3 cloud [m] in ``points_frame``; label: (N, P) int32, 0 = empty slot;
        valid_count: (N,) int32 filled slots.
        manip: (S, F) int32 reference manipulation flags; seq, frame: (N,) int32.
        reset: (N,) int32, nonzero = the world's episode starts here (history filled with now).
        history: previous steps kept (H); proprio: in/out (N, Dp) float32, layout
            :func:`student_layout` (its history slots are read, then shifted when ``advance``).
        point_mask: output (N, P) bool, label != 0.
        points_frame: "root", "heading" or "world" (POINTS_FRAMES; module docstring): the frame
            of ``points``, and so of the keypoint_cloud vectors.
    """
    if points_frame not in POINTS_FRAMES:
        raise KernelArgumentError(f"student_proprio: points_frame must be one of {POINTS_FRAMES}, got {points_frame!r}")
    check_array("joint_q", joint_q, wp.float32, (None, None))
    n, dq = joint_q.shape
    dev = common_device(wrist_pose=wrist_pose, joint_q=joint_q, prev_action=prev_action, keypoints=keypoints,
                        points=points, label=label, valid_count=valid_count, manip=manip, seq=seq, frame=frame,
                        reset=reset, proprio=proprio, point_mask=point_mask)
    check_array("wrist_pose", wrist_pose, wp.transform, (n,))
    check_array("prev_action", prev_action, wp.float32, (n, None))
    check_array("keypoints", keypoints, wp.vec3, (n, None))
    check_array("points", points, wp.vec3, (n, None))
    p = points.shape[1]
    check_array("label", label, wp.int32, (n, p))
    check_array("point_mask", point_mask, wp.bool, (n, p))
    for name, a in (("valid_count", valid_count), ("seq", seq), ("frame", frame), ("reset", reset)):
        check_array(name, a, wp.int32, (n,))
    check_array("manip", manip, wp.int32, (None, None))
    kr, a = keypoints.shape[1], prev_action.shape[1]
    layout = student_layout(dq, a, kr, history)
    width = layout[-1][1] + layout[-1][2]
    check_array("proprio", proprio, wp.float32, (n, width))
    wp.launch(_proprio_kernel, dim=n, device=dev, inputs=[wrist_pose, joint_q, prev_action, manip, seq, frame,
                                                         valid_count, reset, int(bool(advance)), int(history)],
              outputs=[proprio])
    wp.launch(_nearest_kernel, dim=(n, kr), device=dev,
              inputs=[keypoints, points, label, wrist_pose, POINTS_FRAMES.index(points_frame), layout[-1][1]],
              outputs=[proprio, point_mask])


@wp.kernel
def _gather_kernel(src: wp.array(dtype=float, ndim=2), columns: wp.array(dtype=wp.int32),
                   dst: wp.array(dtype=float, ndim=2)):
    w, i = wp.tid()
    dst[w, i] = src[w, columns[i]]


def gather_columns(src, columns, dst) -> None:
    """``dst[w, i] = src[w, columns[i]]``: src (N, D) float32, columns (G,) int32 in [0, D), dst (N, G)."""
    check_array("src", src, wp.float32, (None, None))
    n = src.shape[0]
    check_array("columns", columns, wp.int32, (None,))
    check_array("dst", dst, wp.float32, (n, columns.shape[0]))
    dev = common_device(src=src, columns=columns, dst=dst)
    wp.launch(_gather_kernel, dim=(n, columns.shape[0]), device=dev, inputs=[src, columns], outputs=[dst])


@wp.kernel
def _goal_mask_kernel(reset: wp.array(dtype=wp.int32), rng_counter: wp.array(dtype=wp.int32), seed: int,
                      probability: wp.array(dtype=float), mask: wp.array(dtype=wp.bool, ndim=2)):
    w = wp.tid()
    if reset[w] == 0:
        return
    state = wp.rand_init(seed + rng_counter[0] * 7919, w)
    for g in range(mask.shape[1]):
        mask[w, g] = wp.randf(state) < probability[g]


@wp.kernel
def _advance_kernel(rng_counter: wp.array(dtype=wp.int32)):
    rng_counter[0] = rng_counter[0] + 1


def draw_goal_mask(reset, rng_counter, probability, mask, seed: int = 0) -> None:
    """For each world flagged in ``reset`` (N,) int32, draw goal group g as given with
    ``probability[g]`` (G,) float32 (1: always given, 0: always masked) into ``mask`` (N, G) bool;
    advance ``rng_counter`` (1,) int32, so a captured graph draws anew on every replay."""
    check_array("reset", reset, wp.int32, (None,))
    n = reset.shape[0]
    check_array("rng_counter", rng_counter, wp.int32, (1,))
    check_array("probability", probability, wp.float32, (None,))
    check_array("mask", mask, wp.bool, (n, probability.shape[0]))
    dev = common_device(reset=reset, rng_counter=rng_counter, probability=probability, mask=mask)
    wp.launch(_goal_mask_kernel, dim=n, device=dev, inputs=[reset, rng_counter, int(seed), probability], outputs=[mask])
    wp.launch(_advance_kernel, dim=1, device=dev, inputs=[rng_counter])
