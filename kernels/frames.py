"""Body frames of a batched simulation: keypoints (body frame + offset), per-world body poses
and velocities, and the root-frame canonicalization the observation kernel uses.

The hand's floating root (wrist) has world pose ``(t, q)``. "Root frame" coordinates of a world
point ``p`` are ``R^T (p - t)``, of a world vector ``v`` are ``R^T v``, of a world rotation ``r``
are ``R^-1 r``, where ``R`` is the canonicalizing rotation: the root's full current rotation ``q``
by default (``heading_only=0``), or only its heading (``heading_only=1``: the yaw about world +z
of the root's local +x axis, see :func:`quat.quat_heading`), which keeps gravity along -z.

Bodies are numbered globally (Newton's ``state.body_q``); ``body_world_start[w]`` is world
``w``'s first body and every per-world index list counts from there.
"""

from __future__ import annotations

import warp as wp

from .checks import check_array, common_device
from .quat import quat_heading

wp.set_module_options({"enable_backward": False})

__all__ = ["canonical_rotation", "world_bodies", "keypoints_from_bodies", "body_poses"]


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
    write_rot: int,
    # outputs
    kp_pos: wp.array(dtype=wp.vec3, ndim=2),
    kp_rot: wp.array(dtype=wp.quat, ndim=2),
):
    """One thread = (world w, keypoint k): reads body ``body_world_start[w] + kp_body[k]`` of
    ``body_q`` [m, unit quat]; writes its point ``kp_offset[k]`` in world [m] and, when
    ``write_rot``, the body rotation (``kp_rot`` may be None otherwise)."""
    w, k = wp.tid()
    X = body_q[body_world_start[w] + kp_body[k]]
    kp_pos[w, k] = wp.transform_point(X, kp_offset[k])
    if write_rot != 0:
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
def _body_poses_kernel(
    body_q: wp.array(dtype=wp.transform),
    body_world_start: wp.array(dtype=wp.int32),
    bodies: wp.array(dtype=wp.int32),
    # outputs
    pose: wp.array(dtype=wp.transform, ndim=2),
):
    """One thread = (world w, listed body b): ``pose[w, b] = body_q[body_world_start[w] + bodies[b]]``."""
    w, b = wp.tid()
    pose[w, b] = body_q[body_world_start[w] + bodies[b]]


def keypoints_from_bodies(body_q, body_world_start, kp_body, kp_offset, kp_pos, kp_rot=None) -> None:
    """World positions (and optionally rotations) of points fixed on bodies (body frame + offset).

    Args:
        body_q: (Btot,) transform, all bodies of all worlds (Newton ``state.body_q``).
        body_world_start: (N,) int32, index of each world's first body (``model.body_world_start[:N]``).
        kp_body: (K,) int32, body of each keypoint, counted from the world's first body.
        kp_offset: (K,) vec3, keypoint in its body's frame [m].
        kp_pos: output (N, K) vec3 [m, world]; kp_rot: optional output (N, K) quat, body rotation.
    """
    check_array("body_world_start", body_world_start, wp.int32, (None,))
    check_array("kp_body", kp_body, wp.int32, (None,))
    n, k = body_world_start.shape[0], kp_body.shape[0]
    dev = common_device(body_q=body_q, body_world_start=body_world_start, kp_body=kp_body, kp_offset=kp_offset,
                        kp_pos=kp_pos, kp_rot=kp_rot)
    check_array("body_q", body_q, wp.transform, (None,))
    check_array("kp_offset", kp_offset, wp.vec3, (k,))
    check_array("kp_pos", kp_pos, wp.vec3, (n, k))
    if kp_rot is not None:
        check_array("kp_rot", kp_rot, wp.quat, (n, k))
    if n * k == 0:
        return
    wp.launch(_keypoints_from_bodies_kernel, dim=(n, k), device=dev,
              inputs=[body_q, body_world_start, kp_body, kp_offset, int(kp_rot is not None)], outputs=[kp_pos, kp_rot])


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


def body_poses(body_q, body_world_start, bodies, pose) -> None:
    """Poses of listed bodies in every world.

    Args:
        body_q: (Btot,) transform (Newton ``state.body_q``).
        body_world_start: (N,) int32 first body of each world.
        bodies: (B,) int32 body indices counted from the world's first body.
        pose: output (N, B) transform [m, unit quat xyzw] (a (N, B, 7) float32 buffer seen as
            transforms works: same memory layout).
    """
    check_array("body_world_start", body_world_start, wp.int32, (None,))
    check_array("bodies", bodies, wp.int32, (None,))
    n, b = body_world_start.shape[0], bodies.shape[0]
    dev = common_device(body_q=body_q, body_world_start=body_world_start, bodies=bodies, pose=pose)
    check_array("body_q", body_q, wp.transform, (None,))
    check_array("pose", pose, wp.transform, (n, b))
    if n * b == 0:
        return
    wp.launch(_body_poses_kernel, dim=(n, b), device=dev, inputs=[body_q, body_world_start, bodies], outputs=[pose])
