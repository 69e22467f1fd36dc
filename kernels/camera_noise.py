"""Sim-to-real errors of a depth camera beyond the point noise of `depth.depth_to_points`:

- ``corrupt_depth``: per capture, each pixel with a return loses it (depth 0) with probability
  ``dropout``, else its depth [m] gets N(0, noise_std^2) added (clamped at 0: a negative depth is
  no return). A time-of-flight camera misses pixels at edges and on dark or shiny surfaces, and
  its range error is roughly Gaussian.
- ``jitter_camera_poses``: per episode, the pose the points are back-projected with differs from
  the pose the image is rendered from by a calibration error: a position offset N(0, pos_std^2)
  per world axis [m] and a rotation by the axis-angle vector N(0, rot_std^2) per camera axis
  [rad], applied in the camera frame (``est = (p + dp, q * exp(r))``).

Random numbers come from ``wp.rand_init`` keyed on (seed, a stream number of this module,
a capture or draw counter, the world's key and pixel; the key is the world's index unless a
``keys`` array is given, as in `depth`), so they are independent of the camera-pose and
point-noise draws (switching these on changes no other draw) and a replayed CUDA graph draws
anew."""

from __future__ import annotations

import warp as wp

from .checks import check_array, common_device
from .depth import world_key

wp.set_module_options({"enable_backward": False})

__all__ = ["corrupt_depth", "jitter_camera_poses", "DEPTH_STREAM", "POSE_STREAM"]

DEPTH_STREAM = 2
"""Stream number of the depth noise (the point noise uses the seed itself)."""
POSE_STREAM = 3
"""Stream number of the pose jitter."""


@wp.func
def _stream_state(seed: int, stream: int, counter: int, index: int):
    return wp.rand_init(wp.randi(wp.rand_init(wp.randi(wp.rand_init(seed, stream)), counter)), index)


@wp.kernel
def corrupt_depth_kernel(depth: wp.array(dtype=float, ndim=3), noise_std: float, dropout: float, seed: int,
                         frame: wp.array(dtype=wp.int32), keys: wp.array(dtype=wp.int32)):
    """One thread = one pixel of one world: drop the return or add Gaussian noise, in place."""
    w, v, u = wp.tid()
    d = depth[w, v, u]
    if not (d > 0.0):
        return
    state = _stream_state(seed, DEPTH_STREAM, frame[0], (world_key(keys, w) * depth.shape[1] + v) * depth.shape[2] + u)
    drop = wp.randf(state)
    n = wp.randn(state)
    if drop < dropout:
        depth[w, v, u] = 0.0
    else:
        depth[w, v, u] = wp.max(d + noise_std * n, 0.0)


def corrupt_depth(depth: wp.array, noise_std: float, dropout: float, seed: int, frame: wp.array,
                  keys: wp.array | None = None) -> None:
    """Corrupt ``depth`` (W, H, Wd) float32 [m] in place (module docstring): ``noise_std`` [m],
    ``dropout`` in [0, 1), ``frame`` (1,) int32 the capture counter (the caller advances it),
    ``keys`` optional (W,) int32 world keys (None: the world index)."""
    check_array("depth", depth, wp.float32, (None, None, None))
    check_array("frame", frame, wp.int32, (1,))
    if keys is not None:
        check_array("keys", keys, wp.int32, (depth.shape[0],))
    if not (noise_std >= 0.0 and 0.0 <= dropout < 1.0):
        raise ValueError(f"corrupt_depth: need noise_std >= 0 and dropout in [0, 1), got {noise_std}, {dropout}")
    dev = common_device(depth=depth, frame=frame, **({} if keys is None else {"keys": keys}))
    wp.launch(corrupt_depth_kernel, dim=depth.shape, inputs=[depth, float(noise_std), float(dropout), int(seed), frame,
                                                             keys], device=dev)


@wp.kernel
def jitter_camera_poses_kernel(mask: wp.array(dtype=wp.int32), seed: int, draws: wp.array(dtype=wp.int32),
                               keys: wp.array(dtype=wp.int32), pos_std: float, rot_std: float,
                               cam_pose: wp.array(dtype=wp.transform), cam_pose_est: wp.array(dtype=wp.transform)):
    """One thread = one world: where mask != 0, the erred pose of the world's camera."""
    w = wp.tid()
    if mask[w] == 0:
        return
    state = _stream_state(seed, POSE_STREAM, draws[w], world_key(keys, w))
    dp = pos_std * wp.vec3(wp.randn(state), wp.randn(state), wp.randn(state))
    r = rot_std * wp.vec3(wp.randn(state), wp.randn(state), wp.randn(state))
    angle = wp.length(r)
    dq = wp.quat_identity()
    if angle > 0.0:
        dq = wp.quat_from_axis_angle(r / angle, angle)
    X = cam_pose[w]
    cam_pose_est[w] = wp.transform(wp.transform_get_translation(X) + dp, wp.transform_get_rotation(X) * dq)


def jitter_camera_poses(mask: wp.array, seed: int, draws: wp.array, pos_std: float, rot_std: float,
                        cam_pose: wp.array, cam_pose_est: wp.array, keys: wp.array | None = None) -> None:
    """Write ``cam_pose_est`` (W,) transform for every world with ``mask[w] != 0`` (module
    docstring): ``draws`` (W,) int32 the per-world camera draw counter (keys the numbers; not
    advanced here), ``pos_std`` [m], ``rot_std`` [rad], ``cam_pose`` (W,) the true poses, ``keys``
    optional (W,) int32 world keys (None: the world index)."""
    n = mask.shape[0]
    check_array("mask", mask, wp.int32, (n,))
    check_array("draws", draws, wp.int32, (n,))
    check_array("cam_pose", cam_pose, wp.transform, (n,))
    check_array("cam_pose_est", cam_pose_est, wp.transform, (n,))
    if keys is not None:
        check_array("keys", keys, wp.int32, (n,))
    if not (pos_std >= 0.0 and rot_std >= 0.0):
        raise ValueError(f"jitter_camera_poses: stds must be >= 0, got {pos_std}, {rot_std}")
    dev = common_device(mask=mask, draws=draws, cam_pose=cam_pose, cam_pose_est=cam_pose_est,
                        **({} if keys is None else {"keys": keys}))
    wp.launch(jitter_camera_poses_kernel, dim=n, inputs=[mask, int(seed), draws, keys, float(pos_std), float(rot_std),
                                                         cam_pose], outputs=[cam_pose_est], device=dev)
