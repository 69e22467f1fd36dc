"""`HandObjectWorld`: N parallel Newton worlds (hand on a floating wrist, one object, a table)
stepped by SolverMuJoCo at the control rate, with read-outs refreshed inside the step.

On CUDA, `step()` captures the whole control step (actions -> targets, `substeps` solver
steps, read-outs) into a CUDA graph on its first call and replays it after that; nothing is
allocated per step. On CPU the same calls run eagerly. A caller that captures a larger graph
around the control step (the env's step) calls `_simulate()` inside its own capture instead,
so the world captures nothing of its own then.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from typing import Sequence

import numpy as np
import warp as wp

import mujoco_warp
import newton

import dexplore_kernels as dk

from . import control as ck
from . import readout as rk
from .builder import apply_material, build_model
from .config import SimConfig
from .peak_counts import CAPACITY_OVERFLOWS, fold_overflow, fold_pool_overflow, read_peaks, sizes_from_peaks
from .randomize import (Randomization, group_shape_bins, sample_drive_scales, sample_material, sample_randomization,
                        scale_hand_drives)
from .reset import keep_unmasked_rows, park_unmasked_geoms, write_reset_state

_log = logging.getLogger(__name__)  # progress lines (dexplore.sim.progress)


class HandObjectWorld:
    """The simulation every rollout runs in. Build with :meth:`build`.

    Read-out arrays (Warp, float32 unless noted, world-major, refreshed by every `step()` and
    `reset()`; `torch_views()` gives zero-copy torch views of all of them):

    - `actions` (N, 6 + A): the policy writes here before `step()` (see `dexplore.sim.control`).
    - `wrist_pose` (N, 7): root (palm) body frame, pos [m] + quat xyzw, world.
    - `wrist_vel` (N, 6): the palm frame origin's linear velocity [m/s] and the palm's angular
      velocity [rad/s], world (`dexplore.sim.wrist_velocity`).
    - `joint_q`, `joint_qd` (N, J): finger joints in model order (`finger_names`) [rad, rad/s].
    - `keypoints` (N, K, 3): the spec's tracked keypoints (`HandSpec.tracked_keypoints`: the wrist
      at the palm-aligned MANO wrist) in the world [m] (`keypoint_names`).
    - `body_pose` (N, B, 7): poses of the spec's contact bodies (`contact_body_names`).
    - `object_pose` (N, 7), `object_vel` (N, 6): object frame (volume centroid) pose; COM linear
      [m/s] and angular [rad/s] velocity, world frame.
    - `contacts` (N, B) float32: 1.0 if contact body b touches the object (a MuJoCo contact
      with signed distance <= cfg.contact_dist), else 0.0.
    - `diverged` (N,) int32: 1 once a world's state became NaN/Inf or exceeded the bounds; the
      world is parked at its defaults and stays flagged until `reset()` of that world.
    - `targets` (N, 6 + J) view of the hand's PD targets (wrist coordinates, then fingers).
    - `object_scale` (N,) float32: the object's linear scale in each world (query meshes
      must be scaled by it).
    """

    def __init__(self):  # use HandObjectWorld.build
        raise TypeError("use HandObjectWorld.build(hand, objects, object_index, cfg)")

    @classmethod
    def build(cls, hand, objects: Sequence, object_index: np.ndarray, cfg: SimConfig) -> "HandObjectWorld":
        """Build, finalize and set up the solver.

        Args:
            hand: a `HandSpec` (dexplore.assets).
            objects: `ObjectAsset`s; world w gets objects[object_index[w]].
            object_index: (N,) int array.
            cfg: the simulation config (validated here).
        """
        self = object.__new__(cls)
        cfg.validate()
        if cfg.capacity_file:
            nconmax, njmax = sizes_from_peaks(read_peaks(cfg.capacity_file), cfg.capacity_margin)
            _log.info(f"contact buffers from {cfg.capacity_file}: nconmax {nconmax}, njmax {njmax}")
            cfg = dataclasses.replace(cfg, nconmax=nconmax, njmax=njmax)
        self.cfg, self.hand, self.objects = cfg, hand, list(objects)
        self.object_index = np.asarray(object_index).copy()
        self.rng = np.random.default_rng(cfg.seed)
        self.randomization: Randomization = group_shape_bins(sample_randomization(cfg, self.rng), self.object_index)
        t0 = time.perf_counter()
        with wp.ScopedDevice(cfg.device):
            model, layout, times = build_model(hand, self.objects, self.object_index, self.randomization, cfg)
            self.model, self.layout = model, layout
            n = cfg.world_count
            obj_bodies = np.arange(n) * layout.bodies_per_world + layout.object_body
            self._base_mass = model.body_mass.numpy()[obj_bodies].copy()
            self._base_inertia = model.body_inertia.numpy()[obj_bodies].copy()
            apply_material(model, layout, self.randomization, cfg, self._base_mass, self._base_inertia)
            t1 = time.perf_counter()
            _log.info(f"building {n} worlds: MuJoCo Warp solver ({t1 - t0:.1f} s so far)...")
            self.solver = newton.solvers.SolverMuJoCo(
                model, solver=cfg.solver, integrator=cfg.integrator, cone=cfg.cone, impratio=cfg.impratio,
                iterations=cfg.iterations, ls_iterations=cfg.ls_iterations, njmax=cfg.njmax,
                tolerance=cfg.tolerance or None, ls_tolerance=cfg.ls_tolerance or None,
                nconmax=cfg.nconmax, use_mujoco_contacts=True, enable_multiccd=cfg.multiccd)
            # MuJoCo Warp prints a line per overflowing world and step from inside its kernels;
            # iteration limits are expected to bind during contact-rich exploration, so the
            # overflow bits are the way to watch them, not the console: `_advance` folds the
            # capacity ones into `overflow` after every substep.
            self.solver.mjw_model.opt.warn_overflow = 0
            self._park_z0, self._park_spacing, self._geom_moves = _park_parameters(self.solver)
            self.drive_scale = sample_drive_scales(cfg)
            """(PD-gain scale, effort-limit scale) of the hand per world, float64 (N,) each."""
            if not (np.all(self.drive_scale[0] == 1.0) and np.all(self.drive_scale[1] == 1.0)):
                self._scale_drives()
            t2 = time.perf_counter()
            self.build_times = {**times, "material_s": t1 - t0 - sum(times.values()), "solver_s": t2 - t1}
            self._allocate()
            newton.eval_fk(model, self.state.joint_q, self.state.joint_qd, self.state)
            self._collide()
            self._readouts()
        self.graph = None
        self.substep_probe = None
        """Called after every physics substep when set (device work only, e.g. a
        `dexplore.sim.peak_counts.PeakCounter`); set it before the first step, which captures it."""
        self.build_times["total_s"] = time.perf_counter() - t0
        _log.info(f"built {n} worlds in {self.build_times['total_s']:.1f} s")
        return self

    def _scale_drives(self) -> None:
        """Write the sampled drive scales into the model's hand DOFs and push them into the solver."""
        m, L = self.model, self.layout
        hand_dofs = np.concatenate([np.arange(L.wrist_q, L.wrist_q + 6), L.finger_q])  # coords == DOFs on the hand
        ke, kd, effort = m.joint_target_ke.numpy(), m.joint_target_kd.numpy(), m.joint_effort_limit.numpy()
        scale_hand_drives(ke, kd, effort, hand_dofs, L.dofs_per_world, *self.drive_scale)
        m.joint_target_ke.assign(ke)
        m.joint_target_kd.assign(kd)
        m.joint_effort_limit.assign(effort)
        self.solver.notify_model_changed(newton.ModelFlags.JOINT_DOF_PROPERTIES)

    def set_substeps(self, substeps: int) -> None:
        """Change the number of physics steps per control step (the next `step()` re-captures)."""
        self.cfg = dataclasses.replace(self.cfg, substeps=substeps).validate()
        self.graph = None

    def set_wrist_frame(self, frame: str) -> None:
        """Read wrist residuals in the wrist's own frame ("root") or the world frame ("world");
        see `dexplore.sim.control` (the next `step()` re-captures)."""
        self.cfg = dataclasses.replace(self.cfg, wrist_frame=frame).validate()
        self.graph = None

    # ------------------------------------------------------------------ set-up
    def _allocate(self) -> None:
        m, L, n = self.model, self.layout, self.cfg.world_count
        A, J = len(L.actuated_finger), len(L.finger_q)
        K, B = len(L.keypoint_bodies), len(L.contact_bodies)
        self.action_dim, self.finger_count = 6 + A, J
        self.finger_names, self.keypoint_names = L.finger_names, L.keypoint_names
        self.contact_body_names = L.contact_body_names
        self.state, self._state_1, self.control = m.state(), m.state(), m.control()
        i32 = lambda a: wp.array(np.asarray(a, np.int32), dtype=wp.int32)
        f32 = lambda a: wp.array(np.asarray(a, np.float32), dtype=float)
        self._finger_q, self._finger_lo, self._finger_hi = i32(L.finger_q), f32(L.finger_lower), f32(L.finger_upper)
        self._actuated, self._driver = i32(L.actuated_finger), i32(L.mimic_driver)
        self._mult, self._offset = f32(L.mimic_mult), f32(L.mimic_offset)
        self._kp_body, self._cbodies = i32(L.keypoint_bodies), i32(L.contact_bodies)
        self._kp_off = wp.array(L.keypoint_offsets.reshape(-1, 3), dtype=wp.vec3)
        self._wrist_X_p = wp.transform(*[float(v) for v in L.wrist_X_p])

        self.actions = wp.zeros((n, 6 + A), dtype=float)
        self.wrist_pose = wp.zeros((n, 7), dtype=float)
        self.wrist_vel = wp.zeros((n, 6), dtype=float)
        self.joint_q = wp.zeros((n, J), dtype=float)
        self.joint_qd = wp.zeros((n, J), dtype=float)
        self.keypoints = wp.zeros((n, K), dtype=wp.vec3)
        self.body_pose = wp.zeros((n, B, 7), dtype=float)
        self.object_pose = wp.zeros((n, 7), dtype=float)
        self.object_vel = wp.zeros((n, 6), dtype=float)
        self.contacts = wp.zeros((n, B), dtype=float)
        self._kept_contacts = wp.zeros((n, B), dtype=float)  # the worlds a reset leaves alone
        self.diverged = wp.zeros(n, dtype=wp.int32)
        self.overflow = wp.zeros(n, dtype=wp.int32)
        """(N,) int32: MuJoCo Warp's capacity-overflow bits (`peak_counts.CAPACITY_OVERFLOWS`) of
        each world over the substeps of the last step and the collision pass of any reset since
        (cleared when a step starts); nonzero means contacts or constraint rows were dropped
        (raise `SimConfig.nconmax` / `njmax`, or size them with `capacity_file`)."""
        self.object_scale = f32(self.randomization.shape_scale)
        self._reset_flag = wp.zeros(n, dtype=wp.int32)
        self._amask = wp.zeros(m.articulation_count, dtype=wp.bool)
        self._smask = wp.zeros(n + 1, dtype=wp.bool)
        self._wrist_in = wp.zeros((n, 7), dtype=float)
        self._finger_in = wp.zeros((n, J), dtype=float)
        self._fingerqd_in = wp.zeros((n, J), dtype=float)
        self._object_in = wp.zeros((n, 7), dtype=float)
        self._objvel_in = wp.zeros((n, 6), dtype=float)
        self._wristvel_in = wp.zeros((n, 6), dtype=float)
        self._readout = rk.Readout.of(self)
        # actions that hold the initial pose
        wp.copy(self.control.joint_target_q, m.joint_q)
        self._reset_flag.fill_(1)
        self._launch_hold_actions()
        self._reset_flag.zero_()
        self._torch = None

    # ------------------------------------------------------------------ stepping
    def step(self) -> None:
        """Advance every world by one control step (cfg.control_dt) using `actions`."""
        if not wp.get_device(self.cfg.device).is_cuda:
            self._simulate()
            return
        with wp.ScopedDevice(self.cfg.device):
            if self.graph is None:
                with wp.ScopedCapture() as capture:
                    self._simulate()
                self.graph = capture.graph
            wp.capture_launch(self.graph)

    def _simulate(self) -> None:
        L, cfg, n = self.layout, self.cfg, self.cfg.world_count
        wp.launch(ck.actions_to_targets, dim=n, inputs=[
            self.actions, self.state.joint_q, L.coords_per_world, L.wrist_q, self._wrist_X_p,
            self._finger_q, self._finger_lo, self._finger_hi, self._actuated, self._driver, self._mult,
            self._offset, cfg.wrist_pos_scale, cfg.wrist_rot_scale, int(cfg.wrist_frame == "root")],
            outputs=[self.control.joint_target_q])
        self._advance()

    def step_targets(self, wrist_target, finger_target) -> None:
        """Advance every world by one control step toward PD targets given directly (a deployed
        controller's output, `dexplore.deploy`) instead of `actions`: ``wrist_target`` (N, 7) palm
        pose [m, quat xyzw, world], ``finger_target`` (N, J) [rad] (numpy, Warp or torch).
        Runs eagerly (no graph): it is the simulated robot's path, not training's."""
        L, n, J = self.layout, self.cfg.world_count, self.finger_count
        with wp.ScopedDevice(self.cfg.device):
            wrist = self._as_wp(wrist_target, (n, 7), "wrist_target")
            fingers = self._as_wp(finger_target, (n, J), "finger_target")
            wp.launch(ck.pose_targets_to_joint_targets, dim=n, inputs=[
                wrist, fingers, self.state.joint_q, L.coords_per_world, L.wrist_q, self._wrist_X_p, self._finger_q,
                self._finger_lo, self._finger_hi], outputs=[self.control.joint_target_q])
            self._advance()

    def _advance(self) -> None:
        """The substeps toward the current PD targets, the divergence guard and the read-outs."""
        cfg = self.cfg
        s0, s1 = self.state, self._state_1
        self.overflow.zero_()
        for _ in range(cfg.substeps):
            self.solver.step(s0, s1, self.control, None, cfg.physics_dt)
            wp.launch(fold_overflow, dim=cfg.world_count, inputs=[self.solver.mjw_data.overflow, CAPACITY_OVERFLOWS],
                      outputs=[self.overflow])
            if self.substep_probe is not None:
                self.substep_probe()
            s0, s1 = s1, s0
        if s0 is not self.state:  # odd substeps: bring the result back into self.state
            for name in ("joint_q", "joint_qd", "body_q", "body_qd"):
                wp.copy(getattr(self.state, name), getattr(s0, name))
        self._check_divergence()
        self._readouts()

    def _check_divergence(self) -> None:
        m = self.model
        rk.check_divergence(self)
        # refresh body_q of parked worlds so the read-outs below stay finite
        newton.eval_fk(m, self.state.joint_q, self.state.joint_qd, self.state, mask=self._amask)

    def _readouts(self) -> None:
        rk.read_outs(self)

    # ------------------------------------------------------------------ reset
    def reset(self, mask, wrist_pose, finger_q, object_pose, finger_qd=None, object_vel=None,
              wrist_vel=None) -> None:
        """Write the state of the masked worlds; other worlds are untouched.

        Args (Warp arrays or torch tensors on the world's device, or numpy; only masked rows
        are read):
            mask: (N,) bool or int.
            wrist_pose: (N, 7) palm pose, pos [m] + quat xyzw, world; converted to the 6 wrist
                coordinates (hinge angles wrapped to (-pi, pi]).
            finger_q: (N, J) finger joint positions [rad], model order (mimic joints included).
            object_pose: (N, 7) object pose (frame at the volume centroid).
            finger_qd: (N, J) [rad/s], default 0.  object_vel: (N, 6) COM linear [m/s] +
                angular [rad/s], world, default 0.  wrist_vel: (N, 6) the palm twist as
                `wrist_vel` reads it (origin linear [m/s] + angular [rad/s], world), default 0.
        The PD targets of those worlds are set to the new pose, their action rows to the
        action that holds it (zero wrist residual), and their divergence flag is cleared. Their
        contacts are collided afresh; the other worlds keep the contacts of their last substep
        (the ones a step's reward and terminations judge), so a world's contacts mean the same
        whether or not another world was reset in the step.
        """
        n, J = self.cfg.world_count, self.finger_count
        flag = self._as_wp(mask, (n,), "mask", wp.int32)
        wp.copy(self._reset_flag, flag)
        wp.copy(self._wrist_in, self._as_wp(wrist_pose, (n, 7), "wrist_pose"))
        wp.copy(self._finger_in, self._as_wp(finger_q, (n, J), "finger_q"))
        wp.copy(self._object_in, self._as_wp(object_pose, (n, 7), "object_pose"))
        has_fqd, has_ov, has_wv = finger_qd is not None, object_vel is not None, wrist_vel is not None
        if has_fqd:
            wp.copy(self._fingerqd_in, self._as_wp(finger_qd, (n, J), "finger_qd"))
        if has_ov:
            wp.copy(self._objvel_in, self._as_wp(object_vel, (n, 6), "object_vel"))
        if has_wv:
            wp.copy(self._wristvel_in, self._as_wp(wrist_vel, (n, 6), "wrist_vel"))
        self._reset_flagged(int(has_fqd), int(has_ov), int(has_wv))

    def _reset_flagged(self, has_fqd: int, has_ov: int, has_wv: int) -> None:
        m, L, n = self.model, self.layout, self.cfg.world_count
        wp.launch(write_reset_state, dim=n, inputs=[
            self._reset_flag, self._wrist_in, self._finger_in, self._fingerqd_in, self._object_in, self._objvel_in,
            self._wristvel_in, has_fqd, has_ov, has_wv, L.coords_per_world, L.dofs_per_world, L.wrist_q, self._wrist_X_p, self._finger_q,
            L.object_q, L.object_dof], outputs=[
            self.state.joint_q, self.state.joint_qd, self.control.joint_target_q, self.diverged])
        self._launch_hold_actions()
        dk.world_flags_to_mask(self._reset_flag, m.articulation_world, self._amask)
        newton.eval_fk(m, self.state.joint_q, self.state.joint_qd, self.state, mask=self._amask)
        dk.world_flags_to_global_mask(self._reset_flag, self._smask)
        self.solver.reset(self.state, world_mask=self._smask, flags=0)
        wp.copy(self._kept_contacts, self.contacts)
        self._collide(self._reset_flag if self.cfg.reset_collision == "reset_worlds" else None)
        self._readouts()
        wp.launch(keep_unmasked_rows, dim=self.contacts.shape, inputs=[self._reset_flag, self._kept_contacts],
                  outputs=[self.contacts])

    def _collide(self, only: wp.array | None = None) -> None:
        """MuJoCo's collision detection for the current state, so that `contacts` describes it: a
        step leaves the contacts its last substep found, and a reset moves the bodies without
        colliding them. Kinematics and collision only (no dynamics, no allocation beyond what
        `solver.step` does, so it stays inside a captured graph); the next step recomputes both
        from its own input state. Capacity overflows of the pass (a contact pool too small for
        the reset worlds' contacts) are added to `overflow`.

        ``only`` (N,) int32, 1 = collide: the other worlds' moving geoms are parked out of every
        broad-phase pair first (`park_unmasked_geoms`), so the narrow phase, the pass's cost, runs
        for those worlds alone and the contact pool holds only theirs. None: every world."""
        s = self.solver
        m, d = s.mjw_model, s.mjw_data
        # SolverMuJoCo has no public "collide the current state": the same push (state -> qpos)
        # and the same scoped execution its `step` uses (newton 1.8, pinned in pyproject.toml)
        with s._scoped_mujoco_warp_execution():
            s._update_mjc_data(d, self.model, self.state)
            mujoco_warp.kinematics(m, d)
            if only is not None:
                wp.launch(park_unmasked_geoms, dim=d.geom_xpos.shape, inputs=[
                    only, self._geom_moves, self._park_z0, self._park_spacing], outputs=[d.geom_xpos])
            d.overflow.zero_()  # the pass's own CCD / EPA bits (the next substep clears it again)
            mujoco_warp.collision(m, d)
        n = self.cfg.world_count
        wp.launch(fold_overflow, dim=n, inputs=[d.overflow, CAPACITY_OVERFLOWS], outputs=[self.overflow])
        wp.launch(fold_pool_overflow, dim=n, inputs=[d.nacon, d.ncollision, int(d.naconmax)], outputs=[self.overflow])

    def _launch_hold_actions(self) -> None:
        L = self.layout
        wp.launch(ck.finger_q_to_actions, dim=self.cfg.world_count, inputs=[
            self._reset_flag, self.state.joint_q, L.coords_per_world, self._finger_q, self._finger_lo,
            self._finger_hi, self._actuated], outputs=[self.actions])

    def _as_wp(self, x, shape, name, dtype=float):
        if isinstance(x, wp.array):
            arr = x
        elif type(x).__module__.startswith("torch"):
            arr = wp.from_torch(x.contiguous().to(x.device), dtype=dtype if x.dim() == 1 else None)
        else:
            arr = wp.array(np.asarray(x, dtype=np.int32 if dtype is wp.int32 else np.float32), dtype=dtype,
                           device=self.cfg.device)
        if tuple(arr.shape) != tuple(shape):
            raise ValueError(f"HandObjectWorld: {name} has shape {tuple(arr.shape)}, expected {shape}")
        if arr.dtype == wp.bool and dtype is wp.int32:
            out = wp.empty(shape, dtype=wp.int32, device=self.cfg.device)
            wp.launch(_bool_to_int, dim=shape[0], inputs=[arr], outputs=[out], device=self.cfg.device)
            return out
        if arr.dtype != (wp.float32 if dtype is float else dtype):
            raise ValueError(f"HandObjectWorld: {name} has dtype {arr.dtype}, expected {dtype}")
        return arr

    # ------------------------------------------------------------------ randomization
    def randomize_material(self, mask: np.ndarray, level: float = 1.0, rng: np.random.Generator | None = None) -> None:
        """Re-draw friction, restitution and density scales of the masked worlds (host-side,
        from ``rng``, default the world's generator; shape scale stays) from the config's ranges
        narrowed to the ADR ``level`` (`dexplore.sim.randomize.material_ranges`; 1: the full
        ranges) and push them into the solver. Host work: call it between steps, not per step."""
        mask = np.asarray(mask, bool)
        f, r, d = sample_material(self.cfg, self.rng if rng is None else rng, int(mask.sum()), level)
        self.set_material(mask, f, r, d)

    def set_material(self, mask: np.ndarray, friction: np.ndarray, restitution: np.ndarray,
                     density: np.ndarray) -> None:
        """Set the friction, restitution and density scales of the masked worlds (each array
        holds one value per masked world, in world order) and push them into the solver."""
        mask = np.asarray(mask, bool)
        rnd = self.randomization
        rnd.friction_scale[mask], rnd.restitution_scale[mask], rnd.density_scale[mask] = friction, restitution, density
        apply_material(self.model, self.layout, rnd, self.cfg, self._base_mass, self._base_inertia)
        self.solver.notify_model_changed(newton.ModelFlags.SHAPE_PROPERTIES | newton.ModelFlags.BODY_INERTIAL_PROPERTIES)

    # ------------------------------------------------------------------ torch
    def torch_views(self) -> dict:
        """Zero-copy torch views (made once) of the read-outs, `actions` and `targets`."""
        if self._torch is None:
            import torch  # noqa: F401  (only the learner side needs torch)

            n, L = self.cfg.world_count, self.layout
            v = {name: wp.to_torch(getattr(self, name)) for name in (
                "actions", "wrist_pose", "wrist_vel", "joint_q", "joint_qd", "keypoints", "body_pose", "object_pose",
                "object_vel", "contacts", "diverged", "overflow", "object_scale")}
            tq = wp.to_torch(self.control.joint_target_q).view(n, L.coords_per_world)
            hand_cols = [L.wrist_q + i for i in range(6)] + list(L.finger_q)
            if hand_cols == list(range(hand_cols[0], hand_cols[0] + len(hand_cols))):
                v["targets"] = tq[:, hand_cols[0]:hand_cols[0] + len(hand_cols)]
            self._torch = v
        return self._torch


def _park_parameters(solver) -> tuple[float, float, wp.array]:
    """(z0, spacing [m], moves (G,) int32) for `park_unmasked_geoms` from the built solver.
    ``moves`` marks the geoms MuJoCo Warp's kinematics rewrites: all but the static ones, whose
    body is welded to the world and not under a mocap body (MuJoCo Warp's own rule; their
    positions are computed once at build). Spacing is twice the largest geom reach (bounding
    radius + margin + gap) plus 1 m, so no two parked geoms pass a broad-phase test; z0 puts the
    lowest parked geom that far beyond every static geom (a static plane counts by its
    position, so parked geoms sit on the +z side of a floor or table plane)."""
    m, d = solver.mjw_model, solver.mjw_data
    reach = float(m.geom_rbound.numpy().max() + m.geom_margin.numpy().max() + m.geom_gap.numpy().max())
    spacing = 2.0 * reach + 1.0
    body = m.geom_bodyid.numpy()
    static = (m.body_weldid.numpy()[body] == 0) & (m.body_mocapid.numpy()[m.body_rootid.numpy()[body]] == -1)
    far = 0.0
    if static.any():
        far = float(np.abs(d.geom_xpos.numpy()[:, static]).max() + m.geom_rbound.numpy()[:, static].max())
    moves = wp.array((~static).astype(np.int32), dtype=wp.int32, device=d.geom_xpos.device)
    return far + spacing, spacing, moves


@wp.kernel(enable_backward=False)
def _bool_to_int(x: wp.array[wp.bool], y: wp.array[wp.int32]):
    """One thread = one world: bool -> int32."""
    i = wp.tid()
    y[i] = wp.where(x[i], 1, 0)
