"""`Controller`: the real-time control loop of an exported policy. Each call of `step` takes
one set of robot readings, checks them (shape, unit range, rate), assembles the observation
the policy was trained on, runs the exported model and returns the actuator targets; the
controller keeps the action filter's state, the previous readings (finite-difference
velocities) and the reference frame it tracks.

One signature for every kind of export: ``step(joint_q, wrist_pose, depth=None, goal=None, *,
t, privileged=None, keypoints=None, segmentation=None)``. A state teacher (manifest kind
"teacher") needs ``privileged`` (`TeacherSensing`: object pose, keypoint and body positions from
forward kinematics, contact flags) and refuses ``depth``; a vision student (kind "student",
`student_control`) needs ``depth`` (the camera's image, metres), ``keypoints`` (the hand's
keypoints from forward kinematics) and optionally ``segmentation``, and refuses ``privileged``.
Both need a goal (a reference to track) on the first step."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import DeployError
from .manifest import read_manifest
from .runtime import load_runtime

__all__ = ["Controller", "TeacherSensing", "Targets"]

JOINT_MARGIN = 0.35
"""Readings may leave a joint's range by this much [rad]: calibration, and MuJoCo's soft limits let a hand
pushed hard (a saturating policy in the tests) past them by up to ~0.3 rad; degrees are still caught."""
HAND_REACH = 0.5
"""Keypoints and bodies lie within this distance [m] of the palm (a larger one is in mm, or wrong)."""
WORKSPACE = 5.0
"""Positions lie within this distance [m] of the world origin."""
QUAT_TOLERANCE = 0.01
MAX_LIN_VEL, MAX_ANG_VEL = 10.0, 100.0
"""Bounds of given velocities [m/s], [rad/s] (and joint rates [rad/s])."""


@dataclass(frozen=True)
class TeacherSensing:
    """What a state teacher needs beside the joint positions and the palm pose (world frame,
    float arrays): ``object_pose`` (7,) pos [m] + quat xyzw of the object frame;
    ``keypoints`` (K,) x 3 [m] the hand's tracked keypoints (manifest ``hand.keypoints``);
    ``body_pose`` (B, 7) the contact bodies' poses (``hand.contact_bodies``); ``contacts``
    (B,) 0/1 per contact body. Optional rates, else finite differences of the readings:
    ``joint_qd`` (J,) [rad/s], ``wrist_vel`` (6,) palm linear [m/s] + angular [rad/s] velocity,
    ``object_vel`` (6,) the same for the object."""

    object_pose: np.ndarray
    keypoints: np.ndarray
    body_pose: np.ndarray
    contacts: np.ndarray
    joint_qd: np.ndarray | None = None
    wrist_vel: np.ndarray | None = None
    object_vel: np.ndarray | None = None


@dataclass(frozen=True)
class Targets:
    """One step's output: ``wrist_pose`` (7,) the palm target [m, quat xyzw, world] (an arm's
    IK target); ``finger_q`` (J,) every finger joint's target [rad] (manifest
    ``hand.finger_joints``, mimic joints included); ``actuators`` (A,) the actuated joints'
    targets [rad] (``hand.actuated_joints``: what the hand's motors take); ``action`` and
    ``applied`` (6 + A,) the policy's action and the filtered one; ``frame`` the reference frame
    the step tracked; ``timing`` seconds spent checking, observing and in the model."""

    wrist_pose: np.ndarray
    finger_q: np.ndarray
    actuators: np.ndarray
    action: np.ndarray
    applied: np.ndarray
    frame: int
    timing: dict


def _quat_log(q: np.ndarray) -> np.ndarray:
    """Axis-angle vector [rad] of an xyzw quaternion (the shorter way round)."""
    q = q if q[3] >= 0 else -q
    s = float(np.linalg.norm(q[:3]))
    return np.zeros(3) if s < 1e-12 else q[:3] / s * 2.0 * np.arctan2(s, q[3])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def _conj(q: np.ndarray) -> np.ndarray:
    return np.array([-q[0], -q[1], -q[2], q[3]])


class Controller:
    """The control loop of the export in ``export_dir`` (see the module docstring).
    ``rate_tolerance``: the share of the control period by which the time between two steps
    may differ from it; ``device``: where the model runs ("cpu", or "cuda:N" for TorchScript);
    ``threads``: onnxruntime's intra-op threads (0: its default). A student export takes the
    keyword arguments of `student_control.StudentControl` (``camera_pose``, ``intrinsics``,
    ``image_size``, ``goals``, ``latent``, ``seed``, ``min_height``); a teacher export none."""

    def __init__(self, export_dir: str | Path, *, rate_tolerance: float = 0.2, device: str = "cpu", threads: int = 0,
                 **student):
        self.export_dir = Path(export_dir)
        m = self.manifest = read_manifest(self.export_dir)
        if m["kind"] not in ("teacher", "student"):
            raise DeployError(f"{self.export_dir / 'manifest.json'}: kind {m['kind']!r}: not a teacher or student "
                              f"export")
        if m["kind"] == "teacher" and student:
            raise DeployError(f"{', '.join(sorted(student))}: options of a student export; "
                              f"{self.export_dir} holds a state teacher")
        self.runtime = load_runtime(self.export_dir, m, device, threads)
        h, c = m["hand"], m["control"]
        self.dt, self.rate_tolerance = float(c["dt_s"]), float(rate_tolerance)
        self.J, self.A = len(h["finger_joints"]), len(h["actuated_joints"])
        self.K, self.B = len(h["keypoints"]), len(h["contact_bodies"])
        self.lo, self.hi = np.asarray(h["finger_lower"], np.float32), np.asarray(h["finger_upper"], np.float32)
        self.actuated = np.asarray(h["actuated_slots"], np.int64)
        self._hand = None
        self._corpus = None
        self._observer = None
        self.goal_name: str | None = None
        self.frame = 0
        self._last = None  # (t, joint_q, wrist_pose, object_pose) of the previous step
        self._prev_applied = np.zeros((1, 6 + self.A), np.float32)
        self.last_observation: np.ndarray | None = None
        """The last step's observation row (1, O) float32, as the model saw it (a teacher's)."""
        self.student = None
        if m["kind"] == "student":
            from .student_control import StudentControl

            self.student = StudentControl(self, **student)

    # ------------------------------------------------------------------ goals
    @property
    def goal_names(self) -> list[str]:
        """The references this export can track (manifest ``goals.sequences``)."""
        return [s["name"] for s in self.manifest["goals"]["sequences"]]

    @property
    def finished(self) -> bool:
        """Whether the tracked reference has reached its last frame."""
        return self._observer is not None and self.frame >= self._observer.length - 1

    def _reference(self, goal):
        if not isinstance(goal, str):
            if not hasattr(goal, "keypoints") or not hasattr(goal, "object_id"):
                raise DeployError(f"goal: a reference name or a dexplore.data.Reference, got {type(goal).__name__}")
            return goal
        if goal not in self.goal_names:
            raise DeployError(f"goal {goal!r}: not a reference of this export (manifest goals: "
                              f"{', '.join(self.goal_names[:8])}{' ...' if len(self.goal_names) > 8 else ''})")
        if self._corpus is None:
            from dexplore.data.corpus import load_run_corpus

            g = self.manifest["goals"]
            self._corpus = load_run_corpus(g["corpus"], g["references"])
        return self._corpus.get(goal)

    def hand(self):
        """The export's HandSpec (loaded on first use)."""
        if self._hand is None:
            from dexplore.assets import load_hand

            self._hand = load_hand(self.manifest["hand"]["spec"])
        return self._hand

    def _start(self, goal, joint_q: np.ndarray) -> None:
        from .observer import TeacherObserver

        m = self.manifest
        ref = self._reference(goal)
        if self.student is not None:
            self._observer = self.student.observer(ref)
        else:
            o = m["observation"]
            self._observer = TeacherObserver(self.hand(), ref, o["horizons"], o["heading_only"],
                                             o["surface_max_dist_m"], o["ref_contact_dist_m"], m["control"]["rate_hz"])
        self.goal_name, self.frame, self._last = ref.name, 0, None
        # the action that holds the current pose, as a reset leaves the env's filter
        s = self.actuated
        hold = np.zeros(6 + self.A, np.float32)
        hold[6:] = np.clip(2.0 * (joint_q[s] - self.lo[s]) / (self.hi[s] - self.lo[s]) - 1.0, -1.0, 1.0)
        self._prev_applied[0] = hold

    def reset(self) -> None:
        """Forget the goal, the history and the filter state (the next step needs a goal)."""
        self._observer, self.goal_name, self.frame, self._last = None, None, 0, None

    # ------------------------------------------------------------------ checks
    @staticmethod
    def _array(x, shape: tuple, name: str) -> np.ndarray:
        try:
            a = np.asarray(x, np.float64)
        except (TypeError, ValueError):
            raise DeployError(f"{name}: not a numeric array ({type(x).__name__})") from None
        if a.shape != shape:
            raise DeployError(f"{name}: shape {a.shape}, expected {shape}")
        if not np.all(np.isfinite(a)):
            raise DeployError(f"{name}: holds NaN or Inf")
        return a

    @staticmethod
    def _pose(x, name: str, shape=(7,)) -> np.ndarray:
        p = Controller._array(x, shape, name)
        rows = p.reshape(-1, 7)
        norms = np.linalg.norm(rows[:, 3:], axis=1)
        bad = np.flatnonzero(np.abs(norms - 1.0) > QUAT_TOLERANCE)
        if len(bad):
            raise DeployError(f"{name}: quaternion norm {norms[bad[0]]:.4f}, not 1 (xyzw, unit)")
        far = np.flatnonzero(np.linalg.norm(rows[:, :3], axis=1) > WORKSPACE)
        if len(far):
            raise DeployError(f"{name}: position {rows[far[0], :3].round(3).tolist()} is over {WORKSPACE} m from the "
                              f"origin (metres expected)")
        return p

    def check_joints(self, joint_q) -> np.ndarray:
        """joint_q (J,) [rad] checked against the joints' ranges."""
        h = self.manifest["hand"]
        q = self._array(joint_q, (self.J,), "joint_q")
        out = np.flatnonzero((q < self.lo - JOINT_MARGIN) | (q > self.hi + JOINT_MARGIN))
        if len(out):
            j = out[0]
            raise DeployError(f"joint_q[{j}] ({h['finger_joints'][j]}) = {q[j]:.4f} rad is outside its range "
                              f"[{self.lo[j]:.4f}, {self.hi[j]:.4f}] rad (+- {JOINT_MARGIN}); radians expected")
        return q

    @staticmethod
    def check_near_palm(pts: np.ndarray, wrist: np.ndarray, name: str) -> None:
        d = np.linalg.norm(pts - wrist[:3], axis=1)
        if d.max() > HAND_REACH:
            raise DeployError(f"{name}[{int(d.argmax())}] is {d.max():.3f} m from the palm (over {HAND_REACH} m: "
                              f"metres, world frame expected)")

    def check_time(self, t, check_rate: bool) -> float:
        """``t`` [s], a step period after the last step's (within the tolerance) when ``check_rate``."""
        t = float(t)
        if not np.isfinite(t):
            raise DeployError(f"t: {t} is not a time [s]")
        if check_rate and self._last is not None:
            dt = t - self._last[0]
            if abs(dt - self.dt) > self.rate_tolerance * self.dt:
                raise DeployError(f"t: {dt:.4f} s since the last step; the policy runs at {1.0 / self.dt:.1f} Hz "
                                  f"({self.dt:.4f} s +- {self.rate_tolerance:.0%})")
        return t

    def _check(self, joint_q, wrist_pose, depth, privileged, t, check_rate: bool):
        if depth is not None:
            raise DeployError("depth: this export is a state teacher; it takes privileged=TeacherSensing(...), "
                              "not a depth image")
        if not isinstance(privileged, TeacherSensing):
            raise DeployError(f"privileged: a state teacher needs TeacherSensing(object_pose, keypoints, body_pose, "
                              f"contacts), got {type(privileged).__name__}")
        q = self.check_joints(joint_q)
        wrist = self._pose(wrist_pose, "wrist_pose")
        obj = self._pose(privileged.object_pose, "privileged.object_pose")
        kp = self._array(privileged.keypoints, (self.K, 3), "privileged.keypoints")
        body = self._pose(privileged.body_pose, "privileged.body_pose", (self.B, 7))
        self.check_near_palm(kp, wrist, "privileged.keypoints")
        self.check_near_palm(body[:, :3], wrist, "privileged.body_pose")
        c = self._array(privileged.contacts, (self.B,), "privileged.contacts")
        if not np.all((c == 0.0) | (c == 1.0)):
            raise DeployError(f"privileged.contacts: flags must be 0 or 1, got {c.tolist()}")
        rates = {}
        for name, shape, bound in (("joint_qd", (self.J,), (MAX_ANG_VEL,)), ("wrist_vel", (6,), (MAX_LIN_VEL, MAX_ANG_VEL)),
                                   ("object_vel", (6,), (MAX_LIN_VEL, MAX_ANG_VEL))):
            x = getattr(privileged, name)
            if x is None:
                continue
            v = self._array(x, shape, f"privileged.{name}")
            parts = [v] if len(bound) == 1 else [v[:3], v[3:]]
            for part, b in zip(parts, bound):
                if np.abs(part).max() > b:
                    raise DeployError(f"privileged.{name}: {np.abs(part).max():.3f} exceeds {b} (m/s, rad/s expected)")
            rates[name] = v
        t = self.check_time(t, check_rate)
        return q, wrist, obj, kp, body, c, rates, t

    # ------------------------------------------------------------------ the step
    def step(self, joint_q, wrist_pose, depth=None, goal=None, *, t: float, privileged: TeacherSensing | None = None,
             keypoints=None, segmentation=None) -> Targets:
        """One control step (see the module docstring): ``joint_q`` (J,) [rad] finger joints in
        manifest order; ``wrist_pose`` (7,) palm pose [m, quat xyzw, world]; ``goal`` a reference
        name of the manifest (or a `dexplore.data.Reference`) to start tracking at its frame 0,
        None to go on; ``t`` the readings' time [s] (steps must come at the manifest's rate).
        A student's ``depth``, ``keypoints`` and ``segmentation``: `StudentControl.step`.
        Raises DeployError, changing nothing, when an input is wrong."""
        t0 = time.perf_counter()
        if goal is None and self._observer is None:
            raise DeployError("goal: the first step (and the first after reset()) names the reference to track")
        if self.student is not None:
            return self.student.step(joint_q, wrist_pose, depth, goal, t, privileged, keypoints, segmentation, t0)
        if keypoints is not None or segmentation is not None:
            raise DeployError("keypoints, segmentation: inputs of a student export; a state teacher takes "
                              "privileged=TeacherSensing(...)")
        q, wrist, obj, kp, body, c, rates, t = self._check(joint_q, wrist_pose, depth, privileged, t, goal is None)
        if goal is not None:
            self._start(goal, q.astype(np.float32))
        last = self._last
        dt = None if last is None else t - last[0]
        qd = rates.get("joint_qd")
        if qd is None:
            qd = np.zeros(self.J) if dt is None else (q - last[1]) / dt
        wv = rates.get("wrist_vel")
        if wv is None:
            wv = np.zeros(6) if dt is None else np.concatenate(
                [(wrist[:3] - last[2][:3]) / dt, _quat_log(_quat_mul(wrist[3:], _conj(last[2][3:]))) / dt])
        ov = rates.get("object_vel")
        if ov is None:
            ov = np.zeros(6) if dt is None else np.concatenate(
                [(obj[:3] - last[3][:3]) / dt, _quat_log(_quat_mul(obj[3:], _conj(last[3][3:]))) / dt])
        t1 = time.perf_counter()
        obs = self._observer.observe(self.frame, q, qd, self._prev_applied[0], kp, body, wrist, wv, obj, ov, c)
        t2 = time.perf_counter()
        outputs = self.runtime.run(obs, self._prev_applied, wrist[None].astype(np.float32))
        t3 = time.perf_counter()
        self.last_observation = obs.copy()
        return self.finish((t, q, wrist, obj), outputs, {"check_s": t1 - t0, "observe_s": t2 - t1, "model_s": t3 - t2})

    def finish(self, last: tuple, outputs: tuple, timing: dict) -> Targets:
        """Keep the step's readings ``last`` (t first) and applied action, advance the frame, and
        return the model's ``outputs`` as Targets."""
        action, applied, wrist_t, fingers = outputs
        self._prev_applied[:] = applied
        frame = self.frame
        self.frame = min(self.frame + 1, self._observer.length - 1)
        self._last = last
        f = fingers[0].astype(np.float64)
        return Targets(wrist_pose=wrist_t[0].astype(np.float64), finger_q=f, actuators=f[self.actuated],
                       action=action[0].astype(np.float64), applied=applied[0].astype(np.float64), frame=frame,
                       timing=timing)
