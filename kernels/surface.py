"""Nearest-surface vectors D: from query points to the closest point of an object's mesh.

The object surface is a ``wp.Mesh`` (BVH) built once in the object's own frame (unscaled).
A world's object has pose ``X`` (object frame -> world) and a uniform scale ``s`` (domain
randomization), so a world point ``p`` maps to mesh coordinates ``X^-1(p) / s``; the query runs
there with radius ``max_dist / s`` and the result is scaled back and rotated into the world frame.

Outputs: ``vec`` = nearest surface point minus query point [m, world frame], ``dist`` = its length
[m]; with ``signed=1`` the distance is negative inside a closed, outward-wound mesh (sign from
``wp.mesh_query_point_sign_normal``, the angle-weighted pseudo-normal). When no surface lies
within ``max_dist``, ``dist`` is ``+max_dist`` and ``vec`` has length ``max_dist`` and points from
the query point to the object frame's origin (the zero vector for a point at that origin): a far
point never reads like one on the surface, and its vector still says where the object is. This
holds also for a point that deep inside a mesh: choose ``max_dist`` larger than half the object's
thickness if that matters.
"""

from __future__ import annotations

import warp as wp

from .checks import check_array, common_device

wp.set_module_options({"enable_backward": False})

__all__ = ["surface_vectors", "surface_vectors_frames"]


@wp.func
def _nearest(mesh: wp.uint64, p_world: wp.vec3, pose: wp.transform, scale: float, max_dist: float, use_sign: int):
    p_mesh = wp.transform_point(wp.transform_inverse(pose), p_world) / scale
    r = max_dist / scale
    vec = wp.vec3(0.0)
    dist = max_dist
    hit = int(0)
    if use_sign != 0:
        q = wp.mesh_query_point_sign_normal(mesh, p_mesh, r)
        if q.result:
            v_obj = (wp.mesh_eval_position(mesh, q.face, q.u, q.v) - p_mesh) * scale
            vec = wp.quat_rotate(wp.transform_get_rotation(pose), v_obj)
            dist = wp.length(v_obj)
            hit = 1
            if q.sign < 0.0:
                dist = -dist
    else:
        q = wp.mesh_query_point_no_sign(mesh, p_mesh, r)
        if q.result:
            v_obj = (wp.mesh_eval_position(mesh, q.face, q.u, q.v) - p_mesh) * scale
            vec = wp.quat_rotate(wp.transform_get_rotation(pose), v_obj)
            dist = wp.length(v_obj)
            hit = 1
    if hit == 0:  # no surface within max_dist: max_dist toward the object's origin
        to_origin = wp.transform_get_translation(pose) - p_world
        if wp.length(to_origin) > 0.0:
            vec = wp.normalize(to_origin) * max_dist
    return vec, dist


@wp.kernel
def surface_vectors_kernel(
    points: wp.array(dtype=wp.vec3, ndim=2),
    obj_index: wp.array(dtype=wp.int32),
    mesh_ids: wp.array(dtype=wp.uint64),
    obj_pose: wp.array(dtype=wp.transform),
    obj_scale: wp.array(dtype=float),
    max_dist: float,
    use_sign: int,
    use_mask: int,
    mask: wp.array(dtype=wp.int32),
    # outputs
    vec: wp.array(dtype=wp.vec3, ndim=2),
    dist: wp.array(dtype=float, ndim=2),
):
    """One thread = (world w, query point k): reads ``points[w, k]`` [m, world],
    ``mesh_ids[obj_index[w]]``, ``obj_pose[w]``, ``obj_scale[w]``; writes ``vec[w, k]`` [m, world]
    and ``dist[w, k]`` [m] (only where ``mask[w] != 0`` when ``use_mask``; ``mask`` may be None
    otherwise)."""
    w, k = wp.tid()
    if use_mask != 0:
        if mask[w] == 0:
            return
    v, d = _nearest(mesh_ids[obj_index[w]], points[w, k], obj_pose[w], obj_scale[w], max_dist, use_sign)
    vec[w, k] = v
    dist[w, k] = d


@wp.kernel
def surface_vectors_frames_kernel(
    points: wp.array(dtype=wp.vec3, ndim=2),
    mesh_id: wp.uint64,
    obj_pose: wp.array(dtype=wp.transform),
    scale: float,
    max_dist: float,
    use_sign: int,
    # outputs
    vec: wp.array(dtype=wp.vec3, ndim=2),
    dist: wp.array(dtype=float, ndim=2),
):
    """One thread = (reference frame f, keypoint k) of one sequence and one mesh: reads
    ``points[f, k]`` [m, world] and ``obj_pose[f]``; writes ``vec[f, k]`` [m, world], ``dist[f, k]`` [m]."""
    f, k = wp.tid()
    v, d = _nearest(mesh_id, points[f, k], obj_pose[f], scale, max_dist, use_sign)
    vec[f, k] = v
    dist[f, k] = d


def surface_vectors(
    points: wp.array,
    obj_index: wp.array,
    mesh_ids: wp.array,
    obj_pose: wp.array,
    obj_scale: wp.array,
    max_dist: float,
    vec: wp.array,
    dist: wp.array,
    signed: bool = False,
    mask: wp.array | None = None,
) -> None:
    """Nearest-surface vectors for ``N`` worlds x ``K`` query points.

    Args:
        points: (N, K) vec3, query points [m, world frame].
        obj_index: (N,) int32, each world's object: index into ``mesh_ids``.
        mesh_ids: (M,) uint64, ``wp.Mesh.id`` of each object mesh (object frame, unscaled).
            The meshes must stay alive while the ids are used.
        obj_pose: (N,) transform, object frame -> world [m, unit quat xyzw].
        obj_scale: (N,) float32, uniform object scale (> 0).
        max_dist: search radius [m, world units].
        vec: output (N, K) vec3, nearest surface point minus query point [m, world frame].
        dist: output (N, K) float32, ``|vec|`` [m] (negative inside when ``signed``).
        signed: report negative distances inside closed meshes.
        mask: optional (N,) int32: only rows with ``mask[w] != 0`` are computed, the others
            keep their values (e.g. after resetting some worlds).
    """
    check_array("points", points, wp.vec3, (None, None))
    n, k = points.shape
    dev = common_device(points=points, obj_index=obj_index, mesh_ids=mesh_ids, obj_pose=obj_pose,
                        obj_scale=obj_scale, vec=vec, dist=dist)
    check_array("obj_index", obj_index, wp.int32, (n,))
    check_array("mesh_ids", mesh_ids, wp.uint64, (None,))
    check_array("obj_pose", obj_pose, wp.transform, (n,))
    check_array("obj_scale", obj_scale, wp.float32, (n,))
    check_array("vec", vec, wp.vec3, (n, k))
    check_array("dist", dist, wp.float32, (n, k))
    if mask is not None:
        check_array("mask", mask, wp.int32, (n,), device=dev)
    wp.launch(surface_vectors_kernel, dim=(n, k), device=dev,
              inputs=[points, obj_index, mesh_ids, obj_pose, obj_scale, float(max_dist), int(bool(signed)),
                      int(mask is not None), mask], outputs=[vec, dist])


def surface_vectors_frames(
    points: wp.array,
    mesh_id: int,
    obj_pose: wp.array,
    max_dist: float,
    vec: wp.array,
    dist: wp.array,
    scale: float = 1.0,
    signed: bool = False,
) -> None:
    """Nearest-surface vectors of reference keypoints over ``F`` frames of one sequence (D_hat).

    Args:
        points: (F, K) vec3, reference keypoints per frame [m, world frame].
        mesh_id: ``wp.Mesh.id`` of the sequence's object (object frame, unscaled).
        obj_pose: (F,) transform, reference object pose per frame.
        max_dist: search radius [m].
        vec: output (F, K) vec3 [m, world frame]; dist: output (F, K) float32 [m].
        scale: uniform object scale; signed: as in :func:`surface_vectors`.
    """
    check_array("points", points, wp.vec3, (None, None))
    f, k = points.shape
    dev = common_device(points=points, obj_pose=obj_pose, vec=vec, dist=dist)
    check_array("obj_pose", obj_pose, wp.transform, (f,))
    check_array("vec", vec, wp.vec3, (f, k))
    check_array("dist", dist, wp.float32, (f, k))
    wp.launch(surface_vectors_frames_kernel, dim=(f, k), device=dev,
              inputs=[points, wp.uint64(mesh_id), obj_pose, float(scale), float(max_dist), int(bool(signed))],
              outputs=[vec, dist])
