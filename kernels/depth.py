"""Depth cameras: pinhole rays, random camera poses on a hemisphere, depth -> labelled points.

Camera frame (Newton's ``SensorCamera`` convention): the camera looks along its local ``-Z``,
``+Y`` is up in the image and ``+X`` right. Pixel ``(v, u)`` (row from the top, column from the
left) has its centre at image coordinates ``(u + 0.5, v + 0.5)``; with pinhole intrinsics
``fx, fy, cx, cy`` [px] its ray direction in the camera frame is
``((u + 0.5 - cx) / fx, -(v + 0.5 - cy) / fy, -1)``, normalized. Depth is measured along the
optical axis (``-Z``) [m]: the point of pixel ``(v, u)`` at depth ``d`` is
``d * ((u + 0.5 - cx) / fx, -(v + 0.5 - cy) / fy, -1)`` in the camera frame.

Camera poses: world w's camera sits at ``look_at + r (cos(el) cos(az), cos(el) sin(az), sin(el))``
(world z up, elevation above the table plane) with ``r, el, az`` uniform in their ranges,
and is rotated so that ``-Z`` points at ``look_at`` and the image's up is the world's up
projected into the image (image x = forward x world z; straight down it is world y).

Point noise: each point moves along its pixel's unit ray, away from the camera, by a distance
drawn from U(0, noise) [m]. A time-of-flight camera errs in range along its rays; noise along
the ray keeps every noisy point on its own line of sight (it never moves a hand point "inside"
the object as seen by the camera), while per-axis U(0, noise) would shift every cloud by the
same mean (+noise/2, +noise/2, +noise/2) in the world.

Random numbers come from ``wp.rand_init`` keyed on (seed, a per-world or per-capture counter,
the world's key, pixel), so a replayed CUDA graph draws new numbers on every replay (the
counters live on the device and the kernels advance them). A world's key is its index unless a
``keys`` (W,) int32 array is given: worlds with the same key (and the same counter) draw the same
camera pose and the same point noise, e.g. the repeats of one sequence in an evaluation that
plays a stochastic policy's samples from identical starts.
"""

from __future__ import annotations

import warp as wp

from .checks import check_array, common_device

wp.set_module_options({"enable_backward": False})

__all__ = ["pinhole_rays", "sample_camera_poses", "depth_to_points", "mesh_depth", "LABEL_EMPTY", "LABEL_OBJECT",
           "LABEL_HAND"]

LABEL_EMPTY = 0
LABEL_OBJECT = 1
LABEL_HAND = 2


@wp.kernel
def pinhole_rays_kernel(fx: float, fy: float, cx: float, cy: float, rays: wp.array(dtype=wp.vec3, ndim=4)):
    """One thread = one pixel: origin 0 and the unit direction of pixel (v, u) (module docstring)."""
    v, u = wp.tid()
    d = wp.vec3((float(u) + 0.5 - cx) / fx, -(float(v) + 0.5 - cy) / fy, -1.0)
    rays[v, u, 0, 0] = wp.vec3(0.0)
    rays[v, u, 0, 1] = wp.normalize(d)


def pinhole_rays(fx: float, fy: float, cx: float, cy: float, rays: wp.array) -> None:
    """Fill ``rays`` (H, W, 1, 2) vec3 (Newton's camera-ray bundle: [..., 0] origins, [..., 1]
    unit directions, camera frame) for a pinhole camera with intrinsics [px]."""
    check_array("rays", rays, wp.vec3, (None, None, 1, 2))
    if not (fx > 0.0 and fy > 0.0):
        raise ValueError(f"pinhole_rays: focal lengths must be positive, got fx={fx}, fy={fy}")
    wp.launch(pinhole_rays_kernel, dim=(rays.shape[0], rays.shape[1]), inputs=[fx, fy, cx, cy, rays],
              device=rays.device)


@wp.func
def world_key(keys: wp.array(dtype=wp.int32), w: int) -> int:
    """World w's key for its random numbers: ``keys[w]``, or w when ``keys`` is empty (None)."""
    if keys.shape[0] > 0:
        return keys[w]
    return w


@wp.func
def look_at_rotation(eye: wp.vec3, target: wp.vec3) -> wp.quat:
    """Rotation of a camera at ``eye`` whose -Z points at ``target``, +Y towards world +z (world
    +y when looking straight down or up)."""
    f = wp.normalize(target - eye)
    up = wp.vec3(0.0, 0.0, 1.0)
    r = wp.cross(f, up)
    if wp.length(r) < 1.0e-6:
        r = wp.cross(f, wp.vec3(0.0, 1.0, 0.0))
    r = wp.normalize(r)
    y = wp.cross(r, f)
    m = wp.matrix_from_cols(r, y, -f)
    return wp.quat_from_matrix(m)


@wp.kernel
def sample_camera_poses_kernel(
    mask: wp.array(dtype=wp.int32),
    seed: int,
    draws: wp.array(dtype=wp.int32),
    keys: wp.array(dtype=wp.int32),
    radius_lo: float, radius_hi: float,
    elev_lo: float, elev_hi: float,
    azim_lo: float, azim_hi: float,
    look_at: wp.vec3,
    # outputs
    cam_pose: wp.array(dtype=wp.transform),
    spherical: wp.array(dtype=wp.vec3),
):
    """One thread = one world: where mask != 0, draw (r, el, az) and write the look-at pose."""
    w = wp.tid()
    if mask[w] == 0:
        return
    k = draws[w]
    draws[w] = k + 1
    state = wp.rand_init(wp.randi(wp.rand_init(seed, k)), world_key(keys, w))  # (seed, draw, key), no overflow
    r = wp.randf(state, radius_lo, radius_hi)
    el = wp.randf(state, elev_lo, elev_hi)
    az = wp.randf(state, azim_lo, azim_hi)
    eye = look_at + r * wp.vec3(wp.cos(el) * wp.cos(az), wp.cos(el) * wp.sin(az), wp.sin(el))
    cam_pose[w] = wp.transform(eye, look_at_rotation(eye, look_at))
    spherical[w] = wp.vec3(r, el, az)


def sample_camera_poses(mask: wp.array, seed: int, draws: wp.array, radius: tuple[float, float],
                        elevation: tuple[float, float], azimuth: tuple[float, float], look_at,
                        cam_pose: wp.array, spherical: wp.array, keys: wp.array | None = None) -> None:
    """Re-draw the camera of every world w with ``mask[w] != 0`` (module docstring).

    Args:
        mask: (W,) int32.  seed: the camera generator's seed.
        draws: (W,) int32 per-world draw counter (advanced here; keys the random numbers).
        radius [m], elevation [rad above the table plane], azimuth [rad]: (lo, hi) ranges.
        look_at: (3,) target point, world frame [m].
        cam_pose: (W,) transform camera -> world (written for masked worlds).
        spherical: (W,) vec3 the drawn (radius, elevation, azimuth) (written for masked worlds).
        keys: optional (W,) int32 >= 0 key of each world (module docstring; None: its index).
    """
    n = mask.shape[0]
    check_array("mask", mask, wp.int32, (n,))
    check_array("draws", draws, wp.int32, (n,))
    if keys is not None:
        check_array("keys", keys, wp.int32, (n,))
    check_array("cam_pose", cam_pose, wp.transform, (n,))
    check_array("spherical", spherical, wp.vec3, (n,))
    dev = common_device(mask=mask, draws=draws, cam_pose=cam_pose, spherical=spherical,
                        **({} if keys is None else {"keys": keys}))
    wp.launch(sample_camera_poses_kernel, dim=n, inputs=[
        mask, int(seed), draws, keys, float(radius[0]), float(radius[1]), float(elevation[0]), float(elevation[1]),
        float(azimuth[0]), float(azimuth[1]), wp.vec3(*(float(x) for x in look_at))],
        outputs=[cam_pose, spherical], device=dev)


@wp.kernel
def depth_to_points_kernel(
    depth: wp.array(dtype=float, ndim=3),
    shape_index: wp.array(dtype=wp.uint32, ndim=3),
    shape_label: wp.array(dtype=wp.int32),
    cam_pose: wp.array(dtype=wp.transform),
    fx: float, fy: float, cx: float, cy: float,
    noise: float,
    seed: int,
    frame: wp.array(dtype=wp.int32),
    keys: wp.array(dtype=wp.int32),
    # outputs
    cand_points: wp.array(dtype=wp.vec3, ndim=2),
    cand_label: wp.array(dtype=wp.int32, ndim=2),
):
    """One thread = one pixel of one world: back-project, label by the hit shape, add noise."""
    w, v, u = wp.tid()
    width = depth.shape[2]
    p = v * width + u
    d = depth[w, v, u]
    s = shape_index[w, v, u]
    label = int(LABEL_EMPTY)
    if s != wp.uint32(0xFFFFFFFF) and int(s) < shape_label.shape[0]:
        label = shape_label[int(s)]
    if not (d > 0.0) or not wp.isfinite(d):
        label = int(LABEL_EMPTY)
    if label == int(LABEL_EMPTY):
        cand_points[w, p] = wp.vec3(0.0)
        cand_label[w, p] = int(LABEL_EMPTY)
        return
    ray = wp.vec3((float(u) + 0.5 - cx) / fx, -(float(v) + 0.5 - cy) / fy, -1.0)
    state = wp.rand_init(wp.randi(wp.rand_init(seed, frame[0])), (world_key(keys, w) * depth.shape[1] + v) * width + u)
    along = wp.randf(state, 0.0, noise)
    p_cam = d * ray + along * wp.normalize(ray)
    cand_points[w, p] = wp.transform_point(cam_pose[w], p_cam)
    cand_label[w, p] = label


def depth_to_points(depth: wp.array, shape_index: wp.array, shape_label: wp.array, cam_pose: wp.array,
                    intrinsics: tuple[float, float, float, float], noise: float, seed: int, frame: wp.array,
                    cand_points: wp.array, cand_label: wp.array, keys: wp.array | None = None) -> None:
    """Back-project every pixel into the world, keeping only labelled (object/hand) hits.

    Args:
        depth: (W, H, Wd) float32 depth along the optical axis [m], 0 (or less) = no hit.
        shape_index: (W, H, Wd) uint32 hit shape per pixel, 0xFFFFFFFF = none.
        shape_label: (S,) int32 label of each shape: LABEL_OBJECT, LABEL_HAND, or LABEL_EMPTY
            (table, background: dropped).
        cam_pose: (W,) transform camera -> world.  intrinsics: (fx, fy, cx, cy) [px].
        noise: U(0, noise) [m] along each pixel's ray (module docstring).
        seed: noise seed.  frame: (1,) int32 capture counter (keys the noise; advance it per capture).
        cand_points: (W, H * Wd) vec3 world points [m] (zero where the label is empty).
        cand_label: (W, H * Wd) int32 labels per pixel (row-major pixel order).
        keys: optional (W,) int32 >= 0 key of each world (module docstring; None: its index).
    """
    check_array("depth", depth, wp.float32, (None, None, None))
    n, h, wd = depth.shape
    check_array("shape_index", shape_index, wp.uint32, (n, h, wd))
    check_array("shape_label", shape_label, wp.int32, (None,))
    check_array("cam_pose", cam_pose, wp.transform, (n,))
    check_array("frame", frame, wp.int32, (1,))
    check_array("cand_points", cand_points, wp.vec3, (n, h * wd))
    check_array("cand_label", cand_label, wp.int32, (n, h * wd))
    if keys is not None:
        check_array("keys", keys, wp.int32, (n,))
    if not noise >= 0.0:
        raise ValueError(f"depth_to_points: noise must be >= 0, got {noise}")
    dev = common_device(depth=depth, shape_index=shape_index, shape_label=shape_label, cam_pose=cam_pose,
                        frame=frame, cand_points=cand_points, cand_label=cand_label,
                        **({} if keys is None else {"keys": keys}))
    fx, fy, cx, cy = (float(x) for x in intrinsics)
    wp.launch(depth_to_points_kernel, dim=(n, h, wd), inputs=[
        depth, shape_index, shape_label, cam_pose, fx, fy, cx, cy, float(noise), int(seed), frame, keys],
        outputs=[cand_points, cand_label], device=dev)


@wp.kernel
def mesh_depth_kernel(
    mesh_ids: wp.array(dtype=wp.uint64),
    obj_index: wp.array(dtype=wp.int32),
    obj_pose: wp.array(dtype=wp.transform),
    obj_scale: wp.array(dtype=float),
    cam_pose: wp.array(dtype=wp.transform),
    rays: wp.array(dtype=wp.vec3, ndim=4),
    max_dist: float,
    # outputs
    depth: wp.array(dtype=float, ndim=3),
):
    """One thread = one pixel of one world: the ray against that world's object mesh only."""
    w, v, u = wp.tid()
    d_cam = rays[v, u, 0, 1]
    X = cam_pose[w]
    o = wp.transform_point(X, rays[v, u, 0, 0])
    d = wp.transform_vector(X, d_cam)
    inv = wp.transform_inverse(obj_pose[w])
    s = obj_scale[w]
    # in the unscaled mesh frame the ray is (o_m + t d_m) = X_obj^-1(o + t d) / s: the same t
    q = wp.mesh_query_ray(mesh_ids[obj_index[w]], wp.transform_point(inv, o) / s, wp.transform_vector(inv, d) / s,
                          max_dist)
    out = float(0.0)
    if q.result:
        out = q.t * (-d_cam[2]) / wp.length(d_cam)
    depth[w, v, u] = out


def mesh_depth(mesh_ids: wp.array, obj_index: wp.array, obj_pose: wp.array, obj_scale: wp.array,
               cam_pose: wp.array, rays: wp.array, depth: wp.array, max_dist: float = 10.0) -> None:
    """Depth along the optical axis [m] of each world's object alone (0 where its mesh is not
    hit): a ray cast with ``wp.mesh_query_ray`` against one ``wp.Mesh`` per object (unscaled,
    object frame), posed and scaled per world. The lower bound of a ray caster of our own
    (no hand, no table) that `experiments/bench_camera.py` times beside Newton's tracer.

    Args:
        mesh_ids: (O,) uint64 ``wp.Mesh.id`` per object.  obj_index: (W,) int32 object of each world.
        obj_pose: (W,) transform object -> world.  obj_scale: (W,) float32 uniform scale.
        cam_pose: (W,) transform camera -> world.  rays: (H, Wd, 1, 2) vec3 (`pinhole_rays`).
        depth: (W, H, Wd) float32 output.  max_dist: longest ray [m].
    """
    check_array("rays", rays, wp.vec3, (None, None, 1, 2))
    h, wd = rays.shape[0], rays.shape[1]
    check_array("cam_pose", cam_pose, wp.transform, (None,))
    n = cam_pose.shape[0]
    check_array("mesh_ids", mesh_ids, wp.uint64, (None,))
    check_array("obj_index", obj_index, wp.int32, (n,))
    check_array("obj_pose", obj_pose, wp.transform, (n,))
    check_array("obj_scale", obj_scale, wp.float32, (n,))
    check_array("depth", depth, wp.float32, (n, h, wd))
    dev = common_device(mesh_ids=mesh_ids, obj_index=obj_index, obj_pose=obj_pose, obj_scale=obj_scale,
                        cam_pose=cam_pose, rays=rays, depth=depth)
    wp.launch(mesh_depth_kernel, dim=(n, h, wd), inputs=[mesh_ids, obj_index, obj_pose, obj_scale, cam_pose, rays,
                                                        float(max_dist)], outputs=[depth], device=dev)
