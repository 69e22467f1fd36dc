"""`StudentObservation`: what the vision student sees, from the same env state as the teacher's
observation of the same step.

- ``proprio`` (N, Dp): the wrist pose (world position [m], 6D rotation) and finger joint
  positions [rad] now and at the ``history`` previous control steps, the previous action, the
  reference's manipulation-onset flag at the current frame, an empty-cloud flag, and every robot
  keypoint's vector [m] to its nearest cloud point, in the cloud's frame (the paper's deployment
  mapping); layout ``dexplore_kernels.student_layout``. No velocities, contacts or object state.
- ``points`` (N, P, 3) [m], ``point_mask`` (N, P): the world's depth camera's object-and-hand
  cloud (`dexplore.sim.camera.WorldCamera`) in ``cfg.camera.frame`` (default "root": origin at
  the palm root, rotated by its rotation), re-drawn camera pose at every reset of a world.
- ``goals`` {group: (N, H * d)}: parts of the reference at the env's goal horizons, as the
  teacher's observation holds them (robot-root frame): ``wrist`` (reference wrist position and
  6D rotation, d = 9), ``fingertips`` (the five MANO fingertips, d = 15), ``object`` (reference
  object position and 6D rotation, d = 9). ``goal_mask`` (N, 3) bool says which are given:
  drawn per episode in training (each group given with ``goal_probability``), fixed at
  inference (:func:`parse_goals`).

Every buffer is allocated once; the tensors are zero-copy torch views, overwritten by the next
:meth:`update`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import warp as wp

import dexplore_kernels as dk
from dexplore.sim.camera import CameraConfig, WorldCamera

from .config import EnvConfigError

__all__ = ["GOAL_GROUPS", "StudentObsConfig", "StudentObservation", "parse_goals", "goal_columns"]

GOAL_GROUPS = ("wrist", "fingertips", "object")
"""The sparse goal groups, in ``goal_mask`` column order."""
_MANO_WRIST, _MANO_TIPS = 0, (4, 8, 12, 16, 20)


def parse_goals(text: str) -> tuple[str, ...]:
    """``--goal`` value -> the given groups: "all", "none", or a comma list of GOAL_GROUPS
    ("wrist", "wrist,object"); EnvConfigError naming the bad item otherwise."""
    text = str(text).strip()
    if text == "all":
        return GOAL_GROUPS
    if text == "none":
        return ()
    items = [t.strip() for t in text.split(",")]
    bad = [t for t in items if t not in GOAL_GROUPS]
    if not text or bad:
        raise EnvConfigError(f"--goal {text!r}: unknown goal group {bad[0] if bad else ''!r} "
                             f"(give all, none, or a comma list of {', '.join(GOAL_GROUPS)})")
    return tuple(g for g in GOAL_GROUPS if g in items)


@dataclass(frozen=True)
class StudentObsConfig:
    """The student's observation settings."""

    history: int = 3
    """Previous control steps of wrist pose and joint positions in ``proprio``."""
    goal_probability: tuple[float, float, float] = (0.5, 0.5, 0.5)
    """Training: chance that each goal group (wrist, fingertips, object) is given in an episode."""
    camera: CameraConfig = field(default_factory=CameraConfig)
    """The per-world depth camera."""

    def validate(self) -> "StudentObsConfig":
        if not 0 <= self.history <= 16:
            raise EnvConfigError(f"student history must be in 0..16 steps, got {self.history}")
        if len(self.goal_probability) != len(GOAL_GROUPS) or not all(0.0 <= p <= 1.0 for p in self.goal_probability):
            raise EnvConfigError(f"goal_probability must be {len(GOAL_GROUPS)} values in [0, 1], got "
                                 f"{tuple(self.goal_probability)}")
        try:
            self.camera.validate()
        except ValueError as e:
            raise EnvConfigError(f"camera: {e}") from None
        return self


def goal_columns(obs_layout, horizons) -> dict[str, list[int]]:
    """Columns of the teacher's observation row (``obs_layout``: the env's ``obs_layout``) that
    make each goal group, horizon by horizon."""
    at = {name: (start, size) for name, start, size in obs_layout}
    cols = {g: [] for g in GOAL_GROUPS}
    for j in range(len(horizons)):
        kp, _ = at[f"goal{j}/ref_keypoints"]
        wr, _ = at[f"goal{j}/ref_wrist_rot"]
        op, _ = at[f"goal{j}/ref_obj_pos"]
        orot, _ = at[f"goal{j}/ref_obj_rot"]
        cols["wrist"] += [kp + 3 * _MANO_WRIST + i for i in range(3)] + [wr + i for i in range(6)]
        cols["fingertips"] += [kp + 3 * t + i for t in _MANO_TIPS for i in range(3)]
        cols["object"] += [op + i for i in range(3)] + [orot + i for i in range(6)]
    return cols


class StudentObservation:
    """See the module docstring. ``goals``: None draws the goal mask per episode (training), a
    tuple of GOAL_GROUPS fixes it (inference). ``camera_keys``: `WorldCamera`'s ``keys`` (None:
    every world draws its own camera). Call :meth:`reset` after the env's reset and
    :meth:`update` after every ``env.step``."""

    def __init__(self, env, cfg: StudentObsConfig = StudentObsConfig(), goals: tuple[str, ...] | None = None,
                 seed: int = 0, camera_keys=None):
        self.env, self.cfg, self.seed = env, cfg.validate(), int(seed)
        if goals is not None and any(g not in GOAL_GROUPS for g in goals):
            raise EnvConfigError(f"goals {goals}: groups must be among {GOAL_GROUPS}")
        self.fixed_goals = None if goals is None else tuple(goals)
        w, n = env.world, env.num_envs
        self.camera = WorldCamera(w, cfg.camera, seed=self.seed, keys=camera_keys)
        self.layout = dk.student_layout(w.finger_count, w.action_dim, len(w.keypoint_names), cfg.history)
        self.proprio_dim = self.layout[-1][1] + self.layout[-1][2]
        cols = goal_columns(env.obs_layout, env.cfg.horizons)
        self.goal_dims = {g: len(c) for g, c in cols.items()}
        flat = [c for g in GOAL_GROUPS for c in cols[g]]
        points = self.camera.points
        self.num_points = points.shape[1]
        with wp.ScopedDevice(env.device):
            self._points = wp.array(ptr=points.ptr, dtype=wp.vec3, shape=(n, self.num_points), device=points.device,
                                    copy=False) if points.dtype != wp.vec3 else points
            self._proprio = wp.zeros((n, self.proprio_dim), dtype=float)
            self._point_mask = wp.zeros((n, self.num_points), dtype=wp.bool)
            self._goal_cols = wp.array(np.asarray(flat, np.int32), dtype=wp.int32)
            self._goal_row = wp.zeros((n, len(flat)), dtype=float)
            self._goal_mask = wp.zeros((n, len(GOAL_GROUPS)), dtype=wp.bool)
            prob = self.cfg.goal_probability if goals is None else [float(g in goals) for g in GOAL_GROUPS]
            self._goal_prob = wp.array(np.asarray(prob, np.float32), dtype=float)
            self._rng_counter = wp.zeros(1, dtype=wp.int32)
            self._all = wp.array(np.ones(n, np.int32), dtype=wp.int32)
        self._manip = env.bank.arrays.manip
        self.proprio = wp.to_torch(self._proprio)
        self.points = wp.to_torch(self._points)
        self.point_mask = wp.to_torch(self._point_mask)
        self.goal_mask = wp.to_torch(self._goal_mask)
        row = wp.to_torch(self._goal_row)
        self.goals, o = {}, 0
        for g in GOAL_GROUPS:
            self.goals[g] = row[:, o:o + self.goal_dims[g]]
            o += self.goal_dims[g]

    def reset(self) -> None:
        """Every world starts an episode: new camera pose and goal mask, history = now."""
        self._refresh(self._all, advance=False)

    def update(self, reset: wp.array | None = None) -> None:
        """After ``env.step``: the worlds flagged in ``reset`` (N,) int32 (default: the env's
        ``done``, the worlds it just reset; pass the env's ``no_worlds`` when it does not reset)
        start an episode; every world's history advances one step."""
        self._refresh(self.env.done if reset is None else reset, advance=True)

    def _refresh(self, reset: wp.array, advance: bool) -> None:
        env, w = self.env, self.env.world
        with env._on_device():
            self.camera.redraw(reset)
            self.camera.capture()
            dk.draw_goal_mask(reset, self._rng_counter, self._goal_prob, self._goal_mask, seed=self.seed)
            dk.student_proprio(env.root_pose, w.joint_q, env.prev_action, w.keypoints, self._points,
                               self.camera.point_label, self.camera.valid_count, self._manip, env.seq, env.frame,
                               reset, self.cfg.history, self._proprio, self._point_mask,
                               points_frame=self.cfg.camera.frame, advance=advance)
            dk.gather_columns(env.obs, self._goal_cols, self._goal_row)
