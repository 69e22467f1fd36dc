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
   from the hit shape (table and background dropped), U(0, point_noise) along each ray;
4. `dexplore_kernels.farthest_points`: N points per world (farthest-point sampling from the
   first valid pixel in row-major order), with the count of filled slots.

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
        return self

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
    - `points` (W, N) vec3 (torch (W, N, 3)) float32: world frame [m], as every other read-out
      of the world; empty slots hold 0.
    - `point_label` (W, N) int32: 0 = empty slot, 1 = object, 2 = hand.
    - `valid_count` (W,) int32: filled slots (the first ones), 0 when neither is seen.
    - `cam_pose` (W,) transform: camera -> world (camera looks along -Z, +Y up).
    - `cam_spherical` (W,) vec3: the drawn (radius [m], elevation [rad], azimuth [rad]).

    `render_config` (a `SensorCamera.RenderConfig`) may be changed between captures, e.g. its
    `render_order` (`WorldCamera.RenderOrder`); a CUDA graph captured before keeps the old one.
    """

    RenderOrder = SensorCamera.RenderOrder

    def __init__(self, world, cfg: CameraConfig, seed: int = 0):
        cfg.validate()
        self.world, self.cfg, self.seed = world, cfg, int(seed)
        self.device = wp.get_device(world.cfg.device)
        n, h, wd, pts = world.cfg.world_count, cfg.height, cfg.width, cfg.num_points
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
            self.points = wp.zeros((n, pts), dtype=wp.vec3)
            self.point_label = wp.zeros((n, pts), dtype=wp.int32)
            self.valid_count = wp.zeros(n, dtype=wp.int32)
            self.cam_pose = wp.zeros(n, dtype=wp.transform)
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
                                c.azimuth_range, c.look_at, self.cam_pose, self.cam_spherical)

    def set_poses(self, poses) -> None:
        """Place the cameras explicitly: ``poses`` (W, 7) camera -> world, pos [m] + quat xyzw
        (the camera looks along its -Z, +Y up), numpy or a Warp (W,) transform array. Host copy:
        for tests, viewers and fixed rigs, not per step."""
        n = self.world_count
        if isinstance(poses, wp.array):
            if poses.dtype != wp.transform or tuple(poses.shape) != (n,):
                raise ValueError(f"WorldCamera.set_poses: expected a ({n},) transform array")
            wp.copy(self.cam_pose, poses)
            return
        a = np.asarray(poses, np.float32)
        if a.shape != (n, 7) or not np.all(np.isfinite(a)):
            raise ValueError(f"WorldCamera.set_poses: poses must be ({n}, 7) finite, got shape {a.shape}")
        a = a.copy()
        a[:, 3:] /= np.linalg.norm(a[:, 3:], axis=1, keepdims=True)
        self.cam_pose.assign(wp.array(a, dtype=wp.transform, device=self.device))

    def capture(self) -> None:
        """Render every world's depth and shape index from its camera, then fill `points`,
        `point_label` and `valid_count` (module docstring). Allocates nothing."""
        world, c = self.world, self.cfg
        with wp.ScopedDevice(self.device):
            world.model.bvh_refit_shapes(world.state)
            self.sensor.update(world.state, self.cam_pose, self.rays, forward_depth_image=self.depth,
                               shape_index_image=self.shape_index, render_config=self.render_config,
                               sync_deformables=False)
            dkd.depth_to_points(self.depth, self.shape_index, self.shape_label, self.cam_pose, self.intrinsics,
                                c.point_noise, self.seed, self._frame, self._cand_points, self._cand_label)
            dkp.farthest_points(self._cand_points, self._cand_label, self._start, self._dist, self.points,
                                self.point_label, self.valid_count)
            wp.launch(_advance, dim=1, inputs=[self._frame])

    def torch_views(self) -> dict:
        """Zero-copy torch views (made once): depth (W, H, Wd), points (W, N, 3), point_label
        (W, N), valid_count (W,), cam_pose (W, 7) (pos + quat xyzw)."""
        if self._torch is None:  # wp.to_torch imports torch itself: only a caller that asks needs it
            self._torch = {name: wp.to_torch(getattr(self, name)) for name in (
                "depth", "points", "point_label", "valid_count", "cam_pose")}
        return self._torch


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
