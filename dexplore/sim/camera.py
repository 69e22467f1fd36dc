"""`WorldCamera`: one depth camera per world of a `HandObjectWorld`, its point cloud of the
object and the hand, reduced to a fixed N points per world.

Rendering is Newton's ray tracer, `newton.sensors.SensorCamera` (the renamed
`SensorTiledCamera`): one BVH over every shape of every world, each view tracing only its own
world's shapes. It draws every shape type Newton has (the hands' boxes, capsules, spheres and
meshes, the object's convex hulls, the table), gives the hit shape per pixel, and writes into
our preallocated images; a ray caster of our own would have to re-implement the ray-primitive
tests for every shape type the hand files use (`docs/camera.md`, `experiments/bench_camera.py`).

`capture()` runs, with nothing allocated and nothing read back to the host (graph-capturable
on CUDA):

1. `Model.bvh_refit_shapes(state)`: shape bounds from the current body poses;
2. `SensorCamera.update`: depth along the optical axis and hit shape index per pixel;
3. `dexplore_kernels.depth_to_points`: back-projection to the world frame, object/hand labels
   from the hit shape (table and background dropped), U(0, point_noise) along each ray
   (before it, with the sim-to-real options on, `dexplore_kernels.corrupt_depth`: per-pixel
   Gaussian depth noise and dropped pixels; the back-projection then uses `cam_pose_est`, the
   drawn pose with a per-episode calibration error from `jitter_camera_poses`);
4. `dexplore_kernels.farthest_points`: N points per world (farthest-point sampling from the
   first valid pixel in row-major order), with the count of filled slots;
5. `dexplore_kernels.points_to_root`: the points into the env observations' root frame
   (`CameraConfig.frame`).

Intrinsics: the Orbbec Femto Bolt's NFOV unbinned depth mode as an undistorted pinhole with the
spec field of view, 640 x 576 px, 75 x 65 deg: fx = 320 / tan(37.5 deg), fy = 288 / tan(32.5 deg),
principal point at the centre (`reference-assets/FACTS.md`, section 6), scaled to
`width x height` (fx * width / 640, fy * height / 576), so every resolution keeps that field of
view.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import warp as wp

import newton
from newton.sensors import SensorCamera

import dexplore_kernels.camera_noise as dkn
import dexplore_kernels.depth as dkd
import dexplore_kernels.points as dkp

FEMTO_NFOV_SIZE = (640, 576)
"""(width, height) [px] of the Femto Bolt's NFOV unbinned depth mode."""
FEMTO_NFOV_FOCAL = (320.0 / math.tan(math.radians(37.5)), 288.0 / math.tan(math.radians(32.5)))
"""(fx, fy) [px] of an undistorted pinhole with the NFOV spec field of view (75 x 65 deg)."""


class CameraConfigError(ValueError):
    """A camera option is out of range (one line naming the field)."""


@dataclass(frozen=True)
class CameraConfig:
    """Depth camera and point-cloud options (metres, radians)."""

    width: int = 64
    """Image width [px]; the Femto Bolt intrinsics are scaled to it."""
    height: int = 64
    """Image height [px]."""
    radius_range: tuple[float, float] = (0.5, 0.8)
    """Distance [m] from the camera to `look_at`, drawn uniformly per world."""
    elevation_range: tuple[float, float] = (0.5, 1.2)
    """Angle [rad] of the camera above the table plane, seen from `look_at`, in (0, pi/2]."""
    azimuth_range: tuple[float, float] = (-math.pi, math.pi)
    """Angle [rad] about world z from +x, drawn uniformly."""
    look_at: tuple[float, float, float] = (0.0, 0.0, 0.1)
    """Workspace centre [m], world frame (the table top is z = 0; objects start at the origin)."""
    point_noise: float = 0.01
    """Each point moves away from the camera along its ray by U(0, point_noise) [m]."""
    num_points: int = 512
    """N points per world after farthest-point sampling."""
    depth_noise: float = 0.0
    """Sim-to-real: std [m] of Gaussian noise added to every pixel's depth at every capture (0: off)."""
    pixel_dropout: float = 0.0
    """Sim-to-real: chance in [0, 0.9] that a pixel returns nothing (depth 0) at a capture (0: off)."""
    pose_jitter_pos: float = 0.0
    """Sim-to-real: std [m] per world axis of the camera's calibration error, drawn per episode:
    the image is rendered from the drawn pose, the points back-projected from the erred one (0: off)."""
    pose_jitter_rot: float = 0.0
    """Sim-to-real: std [rad] per camera axis of the calibration error's rotation (axis-angle) (0: off)."""
    frame: str = "root"
    """Frame of `WorldCamera.points`: "root" (the env observations' frame: origin at the palm root,
    rotated by its rotation), "heading" (the same with the root's heading only, for an env with
    `heading_only`), or "world". `WorldCamera.points_world` is always the world frame."""

    def validate(self) -> "CameraConfig":
        """Raise `CameraConfigError` (a ValueError) with one line naming the bad field."""
        def need(ok: bool, field: str, msg: str) -> None:
            if not ok:
                raise CameraConfigError(f"CameraConfig.{field}: {msg}")

        def is_range(name: str) -> tuple[float, float]:
            v = getattr(self, name)
            ok = isinstance(v, (tuple, list)) and len(v) == 2 and all(
                isinstance(x, (int, float)) and math.isfinite(x) for x in v)
            need(ok, name, f"must be a (lo, hi) pair of finite numbers, got {v!r}")
            need(v[0] <= v[1], name, f"lo must be <= hi, got {tuple(v)}")
            return float(v[0]), float(v[1])

        for name in ("width", "height", "num_points"):
            v = getattr(self, name)
            need(isinstance(v, int) and not isinstance(v, bool) and v >= 1, name, f"must be an int >= 1, got {v!r}")
        need(self.width * self.height <= 4096 * 4096, "width", "width * height must be <= 4096 * 4096")
        r = is_range("radius_range")
        need(r[0] > 0.0, "radius_range", f"must be > 0 m, got {r}")
        e = is_range("elevation_range")
        need(0.0 < e[0] and e[1] <= math.pi / 2, "elevation_range", f"must lie in (0, pi/2] rad, got {e}")
        a = is_range("azimuth_range")
        need(a[1] - a[0] <= 2 * math.pi + 1e-9, "azimuth_range", f"must span at most 2 pi rad, got {a}")
        la = self.look_at
        need(isinstance(la, (tuple, list)) and len(la) == 3 and all(
            isinstance(x, (int, float)) and math.isfinite(x) for x in la), "look_at",
            f"must be 3 finite numbers [m], got {la!r}")
        pn = self.point_noise
        need(isinstance(pn, (int, float)) and math.isfinite(pn) and 0.0 <= pn <= 0.1, "point_noise",
             f"must be in [0, 0.1] m, got {pn!r}")
        for name, hi, unit in (("depth_noise", 0.05, "m"), ("pixel_dropout", 0.9, ""), ("pose_jitter_pos", 0.1, "m"),
                               ("pose_jitter_rot", 0.3, "rad")):
            v = getattr(self, name)
            need(isinstance(v, (int, float)) and math.isfinite(v) and 0.0 <= v <= hi, name,
                 f"must be in [0, {hi}]{' ' + unit if unit else ''}, got {v!r}")
        need(self.frame in ("root", "heading", "world"), "frame", f"must be root, heading or world, got {self.frame!r}")
        return self

    @property
    def corrupts_depth(self) -> bool:
        """Whether depth noise or pixel dropout is on."""
        return self.depth_noise > 0.0 or self.pixel_dropout > 0.0

    @property
    def jitters_pose(self) -> bool:
        """Whether the per-episode calibration error is on."""
        return self.pose_jitter_pos > 0.0 or self.pose_jitter_rot > 0.0

    def sim2real_summary(self) -> str:
        """One line of the sim-to-real camera options that are on ("" when none is)."""
        parts = []
        if self.depth_noise:
            parts.append(f"depth noise N(0, {self.depth_noise} m)")
        if self.pixel_dropout:
            parts.append(f"pixel dropout {self.pixel_dropout}")
        if self.jitters_pose:
            parts.append(f"extrinsics error per episode {self.pose_jitter_pos} m / {self.pose_jitter_rot} rad (std)")
        return ", ".join(parts)

    def intrinsics(self) -> tuple[float, float, float, float]:
        """(fx, fy, cx, cy) [px] of the Femto Bolt NFOV pinhole scaled to width x height."""
        w0, h0 = FEMTO_NFOV_SIZE
        return (FEMTO_NFOV_FOCAL[0] * self.width / w0, FEMTO_NFOV_FOCAL[1] * self.height / h0,
                self.width / 2.0, self.height / 2.0)


def shape_labels(model: newton.Model, layout) -> np.ndarray:
    """(shape_count,) int32 label of each model shape: object body -> LABEL_OBJECT, hand body ->
    LABEL_HAND, static shapes (the table) -> LABEL_EMPTY."""
    body = model.shape_body.numpy()
    local = np.where(body >= 0, body % layout.bodies_per_world, -1)
    lab = np.full(body.shape, dkd.LABEL_EMPTY, np.int32)
    lab[(local >= 0) & (local < layout.object_body)] = dkd.LABEL_HAND
    lab[local == layout.object_body] = dkd.LABEL_OBJECT
    return lab


class WorldCamera:
    """One depth camera per world (module docstring).

    Preallocated arrays, filled by `capture()` (W worlds, H x Wd image, N points):

    - `depth` (W, H, Wd) float32: depth along the optical axis [m], 0 where no ray hit.
    - `shape_index` (W, H, Wd) uint32: the hit model shape, 0xFFFFFFFF where none.
    - `points` (W, N, 3) float32 [m] in `cfg.frame` (default the env observations' root frame:
      origin at the palm root at capture time, rotated by its rotation); empty slots hold 0.
    - `points_world` (W, N, 3) float32: the same points in the world frame (the same array as
      `points` when `cfg.frame == "world"`).
    - `point_label` (W, N) int32: 0 = empty slot, 1 = object, 2 = hand.
    - `valid_count` (W,) int32: filled slots (the first ones), 0 when neither is seen.
    - `cam_pose` (W,) transform: camera -> world (camera looks along -Z, +Y up).
    - `cam_pose_est` (W,) transform: the pose the points are back-projected with: `cam_pose`
      itself (the same array) unless the pose jitter is on, then `cam_pose` with the episode's
      calibration error.
    - `cam_spherical` (W,) vec3: the drawn (radius [m], elevation [rad], azimuth [rad]).

    `render_config` (a `SensorCamera.RenderConfig`) may be changed between captures, e.g. its
    `render_order` (`WorldCamera.RenderOrder`); a CUDA graph captured before keeps the old one.

    ``keys`` (W,) ints in [0, 2^31 / (H * Wd)) (optional): worlds with the same key draw the same camera poses,
    calibration errors and depth/point noise (at the same draw and capture counts); without it
    every world draws its own. An evaluation that plays a stochastic policy's samples from
    identical starts keys the worlds by their sequence, so the samples of a sequence differ only
    by the policy's own randomness.
    """

    RenderOrder = SensorCamera.RenderOrder

    def __init__(self, world, cfg: CameraConfig, seed: int = 0, keys=None):
        cfg.validate()
        self.world, self.cfg, self.seed = world, cfg, int(seed)
        self.device = wp.get_device(world.cfg.device)
        n, h, wd, pts = world.cfg.world_count, cfg.height, cfg.width, cfg.num_points
        if keys is not None:
            k = np.asarray(keys)
            top = 2**31 // (h * wd)  # the pixel noise keys (key * H + v) * Wd + u stay in int32
            if k.shape != (n,) or not np.issubdtype(k.dtype, np.integer) or (n and (k.min() < 0 or k.max() >= top)):
                raise ValueError(f"WorldCamera: keys must be ({n},) integers in [0, {top}), got shape {k.shape}, "
                                 f"dtype {k.dtype}")
            keys = wp.array(k.astype(np.int32), dtype=wp.int32, device=self.device)
        self.keys = keys
        self.world_count = n
        self.intrinsics = cfg.intrinsics()
        model = world.model
        with wp.ScopedDevice(self.device):
            self.sensor = SensorCamera(model, load_textures=False)
            self.render_config = SensorCamera.RenderConfig(enable_particles=False, enable_ambient_lighting=False)
            self.rays = wp.zeros((h, wd, 1, 2), dtype=wp.vec3)
            dkd.pinhole_rays(*self.intrinsics, self.rays)
            self.shape_label = wp.array(shape_labels(model, world.layout), dtype=wp.int32)
            self.depth = wp.zeros((n, h, wd), dtype=wp.float32)
            self.shape_index = wp.zeros((n, h, wd), dtype=wp.uint32)
            self._cand_points = wp.zeros((n, h * wd), dtype=wp.vec3)
            self._cand_label = wp.zeros((n, h * wd), dtype=wp.int32)
            self._dist = wp.zeros((n, h * wd), dtype=wp.float32)
            self._start = wp.zeros(n, dtype=wp.int32)
            self.points_world = wp.zeros((n, pts, 3), dtype=wp.float32)
            self.points = self.points_world if cfg.frame == "world" else wp.zeros((n, pts, 3), dtype=wp.float32)
            # the kernels' (W, N) vec3 views of the same memory
            self._points_v = _view(self.points_world, wp.vec3, (n, pts))
            self._points_frame_v = _view(self.points, wp.vec3, (n, pts))
            self._root_pose = _view(world.wrist_pose, wp.transform, (n,))
            self.point_label = wp.zeros((n, pts), dtype=wp.int32)
            self.valid_count = wp.zeros(n, dtype=wp.int32)
            self.cam_pose = wp.zeros(n, dtype=wp.transform)
            self.cam_pose_est = wp.zeros(n, dtype=wp.transform) if cfg.jitters_pose else self.cam_pose
            self.cam_spherical = wp.zeros(n, dtype=wp.vec3)
            self._draws = wp.zeros(n, dtype=wp.int32)
            self._frame = wp.zeros(1, dtype=wp.int32)
            self._mask = wp.zeros(n, dtype=wp.int32)
        self._torch = None
        self.redraw(np.ones(n, np.int32))

    def redraw(self, mask) -> None:
        """New random camera pose for the worlds where ``mask != 0``: (W,) int32 or bool, a Warp
        array or torch tensor on the world's device, or numpy. Device-side (no host sync for
        Warp/torch input)."""
        n = self.world_count
        if isinstance(mask, wp.array):
            m = mask
        elif type(mask).__module__.startswith("torch"):
            m = wp.from_torch(mask.contiguous())
        else:
            a = np.asarray(mask)
            if a.shape != (n,):
                raise ValueError(f"WorldCamera.redraw: mask has shape {a.shape}, expected ({n},)")
            m = wp.array(a.astype(np.int32), dtype=wp.int32, device=self.device)
        if tuple(m.shape) != (n,):
            raise ValueError(f"WorldCamera.redraw: mask has shape {tuple(m.shape)}, expected ({n},)")
        if m.dtype not in (wp.int32, wp.bool):
            raise ValueError(f"WorldCamera.redraw: mask has dtype {wp.types.type_repr(m.dtype)}, expected int32/bool")
        kernel = _bool_mask if m.dtype == wp.bool else _int_mask
        wp.launch(kernel, dim=n, inputs=[m], outputs=[self._mask], device=self.device)
        c = self.cfg
        dkd.sample_camera_poses(self._mask, self.seed, self._draws, c.radius_range, c.elevation_range,
                                c.azimuth_range, c.look_at, self.cam_pose, self.cam_spherical, keys=self.keys)
        if c.jitters_pose:
            dkn.jitter_camera_poses(self._mask, self.seed, self._draws, c.pose_jitter_pos, c.pose_jitter_rot,
                                    self.cam_pose, self.cam_pose_est, keys=self.keys)

    def set_poses(self, poses) -> None:
        """Place the cameras explicitly: ``poses`` (W, 7) camera -> world, pos [m] + quat xyzw
        (the camera looks along its -Z, +Y up), numpy or a Warp (W,) transform array. Host copy:
        for tests, viewers and fixed rigs, not per step. With the pose jitter on, the points are
        back-projected from these poses exactly until the next `redraw` (a placed camera is known)."""
        n = self.world_count
        if isinstance(poses, wp.array):
            if poses.dtype != wp.transform or tuple(poses.shape) != (n,):
                raise ValueError(f"WorldCamera.set_poses: expected a ({n},) transform array")
            wp.copy(self.cam_pose, poses)
            if self.cam_pose_est is not self.cam_pose:
                wp.copy(self.cam_pose_est, poses)
            return
        a = np.asarray(poses, np.float32)
        if a.shape != (n, 7) or not np.all(np.isfinite(a)):
            raise ValueError(f"WorldCamera.set_poses: poses must be ({n}, 7) finite, got shape {a.shape}")
        a = a.copy()
        a[:, 3:] /= np.linalg.norm(a[:, 3:], axis=1, keepdims=True)
        self.cam_pose.assign(wp.array(a, dtype=wp.transform, device=self.device))
        if self.cam_pose_est is not self.cam_pose:
            wp.copy(self.cam_pose_est, self.cam_pose)

    def capture(self) -> None:
        """Render every world's depth and shape index from its camera, then fill `points`,
        `point_label` and `valid_count` (module docstring). Allocates nothing."""
        world, c = self.world, self.cfg
        with wp.ScopedDevice(self.device):
            world.model.bvh_refit_shapes(world.state)
            self.sensor.update(world.state, self.cam_pose, self.rays, forward_depth_image=self.depth,
                               shape_index_image=self.shape_index, render_config=self.render_config,
                               sync_deformables=False)
            if c.corrupts_depth:
                dkn.corrupt_depth(self.depth, c.depth_noise, c.pixel_dropout, self.seed, self._frame, keys=self.keys)
            dkd.depth_to_points(self.depth, self.shape_index, self.shape_label, self.cam_pose_est, self.intrinsics,
                                c.point_noise, self.seed, self._frame, self._cand_points, self._cand_label,
                                keys=self.keys)
            dkp.farthest_points(self._cand_points, self._cand_label, self._start, self._dist, self._points_v,
                                self.point_label, self.valid_count)
            if c.frame != "world":
                dkp.points_to_root(self._points_v, self.point_label, self._root_pose, c.frame == "heading",
                                   self._points_frame_v)
            wp.launch(_advance, dim=1, inputs=[self._frame])

    def torch_views(self) -> dict:
        """Zero-copy torch views (made once): depth (W, H, Wd), points and points_world (W, N, 3),
        point_label (W, N), valid_count (W,), cam_pose (W, 7) (pos + quat xyzw)."""
        if self._torch is None:  # wp.to_torch imports torch itself: only a caller that asks needs it
            self._torch = {name: wp.to_torch(getattr(self, name)) for name in (
                "depth", "points", "points_world", "point_label", "valid_count", "cam_pose")}
        return self._torch


def _view(a: wp.array, dtype, shape) -> wp.array:
    """The same memory seen with another Warp dtype (e.g. (W, N, 3) float32 as (W, N) vec3)."""
    return wp.array(ptr=a.ptr, dtype=dtype, shape=shape, device=a.device, copy=False)


@wp.kernel(enable_backward=False)
def _int_mask(x: wp.array(dtype=wp.int32), y: wp.array(dtype=wp.int32)):
    """One thread = one world: int32 mask -> 0/1."""
    i = wp.tid()
    y[i] = wp.where(x[i] != 0, 1, 0)


@wp.kernel(enable_backward=False)
def _bool_mask(x: wp.array(dtype=wp.bool), y: wp.array(dtype=wp.int32)):
    """One thread = one world: bool mask -> 0/1."""
    i = wp.tid()
    y[i] = wp.where(x[i], 1, 0)


@wp.kernel(enable_backward=False)
def _advance(frame: wp.array(dtype=wp.int32)):
    """Advance the capture counter that keys the point noise."""
    frame[0] = frame[0] + 1
