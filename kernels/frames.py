"""Keypoint mapping M and root-frame canonicalization.

The hand's floating root (wrist) has world pose ``(t, q)``. "Root frame" coordinates of a world
point ``p`` are ``R^T (p - t)``, of a world vector ``v`` are ``R^T v``, of a world rotation ``r``
are ``R^-1 r``, where ``R`` is the canonicalizing rotation: the root's full current rotation ``q``
by default (``heading_only=0``), or only its heading (``heading_only=1``: the yaw about world +z
of the root's local +x axis, see :func:`quat.quat_heading`), which keeps gravity along -z.

Robot keypoints are body frames plus fixed offsets (fingertips are offsets on distal bodies);
the mapping M picks a common subset of robot and reference keypoints by index lists.
"""

from __future__ import annotations

import warp as wp

from .checks import check_array, common_device
from .quat import quat_heading

wp.set_module_options({"enable_backward": False})

__all__ = ["canonical_rotation", "world_bodies", "keypoints_from_bodies", "points_to_root", "vectors_to_root",
           "rotations_to_root", "gather_points"]


@wp.func
def canonical_rotation(q: wp.quat, heading_only: int) -> wp.quat:
    """The rotation whose inverse canonicalizes root-frame quantities (``q`` or its heading)."""
    if heading_only != 0:
        return quat_heading(q)
    return q


@wp.kernel
def _keypoints_from_bodies_kernel(
    body_q: wp.array(dtype=wp.transform),
    body_world_start: wp.array(dtype=wp.int32),
    kp_body: wp.array(dtype=wp.int32),
    kp_offset: wp.array(dtype=wp.vec3),
    # outputs
    kp_pos: wp.array(dtype=wp.vec3, ndim=2),
    kp_rot: wp.array(dtype=wp.quat, ndim=2),
):
    """One thread = (world w, keypoint k): reads body ``body_world_start[w] + kp_body[k]`` of
    ``body_q`` [m, unit quat]; writes its point ``kp_offset[k]`` in world [m] and the body rotation."""
    w, k = wp.tid()
    X = body_q[body_world_start[w] + kp_body[k]]
    kp_pos[w, k] = wp.transform_point(X, kp_offset[k])
    kp_rot[w, k] = wp.transform_get_rotation(X)


@wp.kernel
def _world_bodies_kernel(
    body_q: wp.array(dtype=wp.transform),
    body_qd: wp.array(dtype=wp.spatial_vector),
    body_world_start: wp.array(dtype=wp.int32),
    body_local: int,
    # outputs
    pose: wp.array(dtype=wp.transform),
    vel: wp.array(dtype=wp.spatial_vector),
):
    """One thread = one world ``w``: copies body ``body_world_start[w] + body_local`` of ``body_q``
    and ``body_qd`` into ``pose[w]`` and ``vel[w]``."""
    w = wp.tid()
    i = body_world_start[w] + body_local
    pose[w] = body_q[i]
    vel[w] = body_qd[i]


@wp.kernel
def _points_to_root_kernel(
    points: wp.array(dtype=wp.vec3, ndim=2),
    root_pose: wp.array(dtype=wp.transform),
    heading_only: int,
    as_vectors: int,
    # outputs
    out: wp.array(dtype=wp.vec3, ndim=2),
):
    """One thread = (world w, point k): ``out = R^T (p - t)`` (points) or ``R^T p`` (vectors)."""
    w, k = wp.tid()
    X = root_pose[w]
    r = canonical_rotation(wp.transform_get_rotation(X), heading_only)
    p = points[w, k]
    if as_vectors == 0:
        p = p - wp.transform_get_translation(X)
    out[w, k] = wp.quat_rotate_inv(r, p)


@wp.kernel
def _rotations_to_root_kernel(
    rots: wp.array(dtype=wp.quat, ndim=2),
    root_pose: wp.array(dtype=wp.transform),
    heading_only: int,
    # outputs
    out: wp.array(dtype=wp.quat, ndim=2),
):
    """One thread = (world w, rotation k): ``out = R^-1 * rots[w, k]``."""
    w, k = wp.tid()
    r = canonical_rotation(wp.transform_get_rotation(root_pose[w]), heading_only)
    out[w, k] = wp.mul(wp.quat_inverse(r), rots[w, k])


@wp.kernel
def _gather_points_kernel(
    src: wp.array(dtype=wp.vec3, ndim=2),
    index: wp.array(dtype=wp.int32),
    # outputs
    out: wp.array(dtype=wp.vec3, ndim=2),
):
    """One thread = (world w, mapped point m): ``out[w, m] = src[w, index[m]]``."""
    w, m = wp.tid()
    out[w, m] = src[w, index[m]]


def keypoints_from_bodies(body_q, body_world_start, kp_body, kp_offset, kp_pos, kp_rot) -> None:
    """World positions and rotations of robot keypoints (body frame + offset).

    Args:
        body_q: (Btot,) transform, all bodies of all worlds (Newton ``state.body_q``).
        body_world_start: (N,) int32, index of each world's first body (``model.body_world_start[:N]``).
        kp_body: (K,) int32, body of each keypoint, counted from the world's first body.
        kp_offset: (K,) vec3, keypoint in its body's frame [m].
        kp_pos: output (N, K) vec3 [m, world]; kp_rot: output (N, K) quat, body rotation.
    """
    check_array("body_world_start", body_world_start, wp.int32, (None,))
    check_array("kp_body", kp_body, wp.int32, (None,))
    n, k = body_world_start.shape[0], kp_body.shape[0]
    dev = common_device(body_q=body_q, body_world_start=body_world_start, kp_body=kp_body, kp_offset=kp_offset,
                        kp_pos=kp_pos, kp_rot=kp_rot)
    check_array("body_q", body_q, wp.transform, (None,))
    check_array("kp_offset", kp_offset, wp.vec3, (k,))
    check_array("kp_pos", kp_pos, wp.vec3, (n, k))
    check_array("kp_rot", kp_rot, wp.quat, (n, k))
    wp.launch(_keypoints_from_bodies_kernel, dim=(n, k), device=dev,
              inputs=[body_q, body_world_start, kp_body, kp_offset], outputs=[kp_pos, kp_rot])


def world_bodies(body_q, body_qd, body_world_start, body_local: int, pose, vel) -> None:
    """Per-world pose and velocity of one body (e.g. the hand root or the object).

    Args:
        body_q: (Btot,) transform; body_qd: (Btot,) spatial_vector (Newton ``state.body_q/body_qd``).
        body_world_start: (N,) int32 first body of each world; body_local: body index within a world.
        pose: output (N,) transform; vel: output (N,) spatial_vector (linear first, world frame).
    """
    check_array("body_world_start", body_world_start, wp.int32, (None,))
    n = body_world_start.shape[0]
    dev = common_device(body_q=body_q, body_qd=body_qd, body_world_start=body_world_start, pose=pose, vel=vel)
    check_array("body_q", body_q, wp.transform, (None,))
    check_array("body_qd", body_qd, wp.spatial_vector, (body_q.shape[0],))
    check_array("pose", pose, wp.transform, (n,))
    check_array("vel", vel, wp.spatial_vector, (n,))
    wp.launch(_world_bodies_kernel, dim=n, device=dev, inputs=[body_q, body_qd, body_world_start, int(body_local)],
              outputs=[pose, vel])


def _to_root(points, root_pose, out, heading_only, as_vectors):
    check_array("points", points, wp.vec3, (None, None))
    n, k = points.shape
    dev = common_device(points=points, root_pose=root_pose, out=out)
    check_array("root_pose", root_pose, wp.transform, (n,))
    check_array("out", out, wp.vec3, (n, k))
    wp.launch(_points_to_root_kernel, dim=(n, k), device=dev,
              inputs=[points, root_pose, int(bool(heading_only)), as_vectors], outputs=[out])


def points_to_root(points, root_pose, out, heading_only: bool = False) -> None:
    """World points (N, K) vec3 [m] -> root-frame points ``out`` (N, K) vec3 [m]; root_pose (N,) transform."""
    _to_root(points, root_pose, out, heading_only, 0)


def vectors_to_root(vectors, root_pose, out, heading_only: bool = False) -> None:
    """World vectors (N, K) vec3 -> root-frame vectors ``out`` (N, K) vec3 (rotation only)."""
    _to_root(vectors, root_pose, out, heading_only, 1)


def rotations_to_root(rots, root_pose, out, heading_only: bool = False) -> None:
    """World rotations (N, K) quat -> root-frame rotations ``out`` (N, K) quat."""
    check_array("rots", rots, wp.quat, (None, None))
    n, k = rots.shape
    dev = common_device(rots=rots, root_pose=root_pose, out=out)
    check_array("root_pose", root_pose, wp.transform, (n,))
    check_array("out", out, wp.quat, (n, k))
    wp.launch(_rotations_to_root_kernel, dim=(n, k), device=dev,
              inputs=[rots, root_pose, int(bool(heading_only))], outputs=[out])


def gather_points(src, index, out) -> None:
    """Mapped keypoints: ``out[w, m] = src[w, index[m]]``; src (N, K) vec3, index (M,) int32, out (N, M) vec3."""
    check_array("src", src, wp.vec3, (None, None))
    check_array("index", index, wp.int32, (None,))
    n, m = src.shape[0], index.shape[0]
    dev = common_device(src=src, index=index, out=out)
    check_array("out", out, wp.vec3, (n, m))
    wp.launch(_gather_points_kernel, dim=(n, m), device=dev, inputs=[src, index], outputs=[out])
