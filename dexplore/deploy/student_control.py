"""The vision student's side of `Controller`: the camera it was given, the checks of a depth
image, and one step (depth -> points -> observation with history and onset flag -> model).

The camera's intrinsics come from the manifest (``camera``: fx, fy, cx, cy [px] of its width x
height image), or from ``intrinsics`` and ``image_size`` for another image (another resolution
or a calibrated camera); its pose (camera -> world, pos [m] + quat xyzw; the camera looks along
its -Z, +Y up) must be given: the students train on random poses over a hemisphere, a robot's
camera sits where its rig holds it (``Controller(..., camera_pose=...)`` or
`StudentControl.set_camera_pose`). The world frame is the env's: z up, the table top at z = 0.

The latent: ``latent="sample"`` draws eps ~ N(0, I) at the start of every episode (a step
with a goal) from a generator seeded with ``seed`` and holds it for the episode, as training
and evaluation do; ``latent="mean"`` feeds eps = 0, the prior's mean."""

from __future__ import annotations

import time

import numpy as np

from .errors import DeployError

__all__ = ["StudentControl", "MAX_DEPTH"]

MAX_DEPTH = 10.0
"""Largest depth accepted [m] (the Femto Bolt reaches about 5.5 m; a larger value is millimetres)."""


class StudentControl:
    """Student options of `Controller` (module docstring): ``camera_pose`` (7,);
    ``intrinsics`` (fx, fy, cx, cy) [px] with ``image_size`` (H, W) [px]; ``goals`` the given
    goal groups ("all", "none", or a comma list of wrist, fingertips, object); ``latent``
    "sample" or "mean"; ``seed`` of the latent draws; ``min_height`` [m]: without a
    segmentation, pixels whose point lies at or below this world height (the table) are dropped."""

    def __init__(self, ctl, camera_pose=None, intrinsics=None, image_size=None, goals: str = "all",
                 latent: str = "sample", seed: int = 0, min_height: float = 0.005):
        from dexplore.env.config import EnvConfigError
        from dexplore.env.student_obs import GOAL_GROUPS, parse_goals

        import dexplore_kernels as dk

        from .manifest import MANIFEST

        self.ctl, m = ctl, ctl.manifest
        version = m["observation"].get("version", 1) if isinstance(m["observation"], dict) else None
        if version != dk.STUDENT_OBS_VERSION:
            raise DeployError(f"{ctl.export_dir / MANIFEST}: a student export of observation version {version!r}, this "
                              f"dexplore makes version {dk.STUDENT_OBS_VERSION} (its inputs meant other things: "
                              f"distill and export it again)")
        cam = m["camera"]
        if (intrinsics is None) != (image_size is None):
            raise DeployError("intrinsics and image_size: give both (another camera image) or neither (the manifest's)")
        if intrinsics is None:
            intrinsics, image_size = (cam["fx"], cam["fy"], cam["cx"], cam["cy"]), (cam["height"], cam["width"])
        k = np.asarray(intrinsics, np.float64)
        if k.shape != (4,) or not np.all(np.isfinite(k)) or k[0] <= 0 or k[1] <= 0:
            raise DeployError(f"intrinsics: (fx, fy, cx, cy) px with fx, fy > 0 expected, got {intrinsics!r}")
        if len(image_size) != 2 or min(int(x) for x in image_size) < 1:
            raise DeployError(f"image_size: (height, width) px expected, got {image_size!r}")
        self.intrinsics, self.image_size = tuple(float(x) for x in k), (int(image_size[0]), int(image_size[1]))
        if latent not in ("sample", "mean"):
            raise DeployError(f"latent: 'sample' (eps drawn per episode) or 'mean' (eps = 0), got {latent!r}")
        try:
            given = parse_goals(goals)
        except EnvConfigError as e:
            raise DeployError(str(e).replace("--goal", "goals")) from None
        self.goals = given
        self.goal_mask = np.array([[float(g in given) for g in GOAL_GROUPS]], np.float32)
        self.latent, self.rng = latent, np.random.default_rng(seed)
        self.latent_dim = int(m["latent"]["dim"])
        self.eps = np.zeros((1, self.latent_dim), np.float32)
        self.min_height = float(min_height)
        self.camera_pose = None if camera_pose is None else self._camera_pose(camera_pose)
        self.last_inputs: dict | None = None
        """The last step's model inputs (float32 arrays by manifest input name)."""

    def _camera_pose(self, pose) -> np.ndarray:
        return self.ctl._pose(pose, "camera_pose").astype(np.float32)

    def set_camera_pose(self, pose) -> None:
        """Move the camera: (7,) camera -> world, pos [m] + quat xyzw."""
        self.camera_pose = self._camera_pose(pose)

    def observer(self, reference):
        from .student_observer import StudentObserver

        obs = StudentObserver(self.ctl.manifest, self.ctl.hand(), reference, self.intrinsics, self.image_size)
        self.eps[:] = self.rng.standard_normal((1, self.latent_dim)) if self.latent == "sample" else 0.0
        return obs

    # ------------------------------------------------------------------ checks
    def check_depth(self, depth) -> np.ndarray:
        h, w = self.image_size
        if depth is None:
            raise DeployError(f"depth: a vision student needs the camera's depth image ({h}, {w}) [m]")
        a = np.asarray(depth)
        if a.dtype.kind in "iub":
            raise DeployError(f"depth: integer image ({a.dtype}; raw millimetres?): float metres expected")
        if a.dtype.kind != "f":
            raise DeployError(f"depth: not a float image ({a.dtype})")
        if a.shape != (h, w):
            raise DeployError(f"depth: shape {a.shape}, expected ({h}, {w}) (manifest camera, or image_size)")
        if not np.all(np.isfinite(a)):
            raise DeployError("depth: holds NaN or Inf (write 0 where the camera has no return)")
        if a.min() < 0.0:
            raise DeployError(f"depth: negative value {a.min():.4f} (metres along the optical axis, 0 = no return)")
        if a.max() > MAX_DEPTH:
            raise DeployError(f"depth: {a.max():.1f} exceeds {MAX_DEPTH} m: metres expected (a millimetre image? "
                              f"divide it by 1000)")
        return a.astype(np.float32)

    def check_segmentation(self, seg) -> np.ndarray | None:
        if seg is None:
            return None
        a = np.asarray(seg)
        if a.shape != self.image_size:
            raise DeployError(f"segmentation: shape {a.shape}, expected {self.image_size} (the depth image's)")
        if a.dtype.kind not in "iub" or not np.isin(a, (0, 1, 2)).all():
            raise DeployError("segmentation: integer labels per pixel expected: 0 drop (table, background, arm), "
                              "1 object, 2 hand")
        return a.astype(np.int64)

    # ------------------------------------------------------------------ the step
    def step(self, joint_q, wrist_pose, depth, goal, t, privileged, keypoints, segmentation, t0: float):
        """`Controller.step` of a student: ``depth`` (H, W) float [m] along the optical axis, 0 =
        no return; ``keypoints`` (K, 3) [m, world] the hand's keypoints (manifest
        ``hand.keypoints``) from forward kinematics; ``segmentation`` (H, W) int or None (module
        and class docstrings)."""
        ctl = self.ctl
        if privileged is not None:
            raise DeployError("privileged: a vision student takes no privileged readings (depth, keypoints instead)")
        if self.camera_pose is None:
            raise DeployError("camera_pose: a vision student needs the camera's pose (Controller(..., "
                              "camera_pose=(x, y, z, qx, qy, qz, qw)), camera -> world, m)")
        q = ctl.check_joints(joint_q)
        wrist = ctl._pose(wrist_pose, "wrist_pose")
        if keypoints is None:
            raise DeployError(f"keypoints: a vision student needs the hand's {ctl.K} keypoints (K, 3) [m, world] from "
                              f"forward kinematics")
        kp = ctl._array(keypoints, (ctl.K, 3), "keypoints")
        ctl.check_near_palm(kp, wrist, "keypoints")
        d = self.check_depth(depth)
        seg = self.check_segmentation(segmentation)
        t = ctl.check_time(t, goal is None)
        if goal is not None:
            ctl._start(goal, q.astype(np.float32))
        obs = ctl._observer
        t1 = time.perf_counter()
        obs.points_from_depth(d, seg, self.camera_pose, wrist.astype(np.float32), self.min_height)
        t2 = time.perf_counter()
        x = obs.observe(ctl.frame, goal is not None, q, ctl._prev_applied[0], kp, wrist)
        x.update(goal_mask=self.goal_mask, eps=self.eps.copy(), prev_applied=ctl._prev_applied.copy(),
                 wrist_pose=wrist[None].astype(np.float32))
        t3 = time.perf_counter()
        names = list(ctl.manifest["io"]["inputs"])
        outputs = ctl.runtime.run(*(x[n] for n in names))
        t4 = time.perf_counter()
        self.last_inputs = x
        return ctl.finish((t, q, wrist, None), outputs, {"check_s": t1 - t0, "points_s": t2 - t1,
                                                         "observe_s": t3 - t2, "model_s": t4 - t3})
