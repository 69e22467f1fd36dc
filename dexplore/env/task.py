"""`DexploreEnv`: the vectorized reference-tracking task with reference-scoped exploration.

Each of ``world_count`` Newton worlds tracks one reference sequence of the corpus (worlds
are dealt round-robin over the sequences; a world's object is fixed when the model is
built, and at every reset it draws a new sequence among those of its object). It follows
rsl_rl's ``VecEnv`` contract: ``step(actions) -> (obs, reward, done, extras)`` with
``extras["time_outs"]`` and ``extras["log"]`` (per-term rewards ``Episode_Reward/<term>``,
per-criterion termination rates ``Episode_Termination/<criterion>``, ``success_rate``,
``success_from_frame_0`` (the same among episodes that started at frame 0, as evaluation's
do), ``diverged_worlds``, ``overflow_worlds`` (worlds whose contacts or constraint rows MuJoCo
Warp dropped in the step), ``mean_frame``, ``start_from_cache``).

One step, all on the device and (on CUDA) one captured graph: the world's control step
(actions -> PD targets, substeps, read-outs), the frame advance, D and C, the fused reward,
terminations I-V, the RSE counters, the start-state cache, then the reset of every done
world (sequence, prioritized start frame, cached or palm-initialized start state) and the
observation assembly. Every buffer is allocated once; ``obs``/``reward``/``done`` are torch
views of Warp arrays (zero-copy), overwritten by the next step.
"""

from __future__ import annotations

import logging
from contextlib import contextmanager
from dataclasses import replace

import numpy as np
import torch
import warp as wp

import dexplore_kernels as dk
from dexplore.sim.config import SimConfig
from dexplore.sim.world import HandObjectWorld

from . import hand_points as hp
from . import sim2real_kernels as s2r
from . import step_kernels as sk
from .config import EnvConfig, EnvConfigError
from .reference_bank import build_reference_bank
from .scopes import ReferenceScopes
from .sim2real import draw_latency, obs_noise_std

__all__ = ["DexploreEnv", "resolve_device"]

_log = logging.getLogger(__name__)

_CACHE_FIELDS = ("valid", "scale", "wrist", "wristv", "fq", "fqd", "obj", "objv", "action")
"""The start cache's arrays (``cache_<name>``), as checkpoints keep them."""


def resolve_device(device: str) -> str:
    """"auto" -> "cuda:0" when Warp sees a CUDA device, else "cpu"; any other name comes back as
    given when Warp has that device, else EnvConfigError naming it and the devices there are."""
    if device == "auto":
        return "cuda:0" if wp.is_cuda_available() else "cpu"
    try:
        wp.get_device(device)
    except (RuntimeError, ValueError):  # "cuda" without a driver; "cuda:3" on a 1-GPU machine; "gpu"
        have = ", ".join(d.alias for d in wp.get_devices())
        raise EnvConfigError(f"device {device!r}: not a device of this machine (Warp sees: {have})") from None
    return device


def _view(a: wp.array, dtype, shape) -> wp.array:
    """The same memory seen with another Warp dtype (e.g. (N, 7) float32 as (N,) transform)."""
    return wp.array(ptr=a.ptr, dtype=dtype, shape=shape, device=a.device, copy=False)


class DexploreEnv:
    """See the module docstring. Build with ``DexploreEnv(hand, corpus, cfg, sim_cfg)``."""

    def __init__(self, hand, corpus, cfg: EnvConfig, sim_cfg: SimConfig | None = None, objects=None,
                 world_sequences: np.ndarray | None = None):
        """Args:
            hand: a :class:`dexplore.assets.HandSpec`.
            corpus: a :class:`dexplore.data.Corpus` (or any object with ``references``).
            cfg: the task config; ``sim_cfg`` the world's (its world_count, device and seed
                are replaced by cfg's).
            objects: optional preloaded ``ObjectAsset``s by name (default: loaded from the library).
            world_sequences: optional (world_count,) sequence index of each world (evaluation:
                one world per sequence); default: a seeded round-robin deal.
        """
        from .handedness import load_env_object, match_hand_side, object_key, to_object_frame

        self.strict = cfg.task == "strict"
        if self.strict:  # the strict tracker: DexploreEnv's task with robot targets and fixed thresholds
            from .strict import strict_env_config

            cfg = strict_env_config(cfg)
        self.cfg = cfg.validate()
        self.hand = hand
        self.device = resolve_device(cfg.device)
        self._cuda = self.device.startswith("cuda")
        n = cfg.world_count
        refs = match_hand_side(list(corpus.references), hand.side, cfg.mirror_references)
        names = sorted({object_key(r) for r in refs})
        objects = objects or {}
        self.objects = [objects[nm] if nm in objects else load_env_object(nm, cfg.object_mesh_repair) for nm in names]
        self.object_names = names
        refs = [to_object_frame(r, self.objects[names.index(object_key(r))]) for r in refs]
        sim_cfg = replace(sim_cfg or SimConfig(world_count=n), world_count=n, device=self.device, seed=cfg.seed)
        self.control_dt = sim_cfg.control_dt
        with wp.ScopedDevice(self.device):
            self._meshes = [wp.Mesh(points=wp.array(np.asarray(o.mesh.vertices, np.float32), dtype=wp.vec3),
                                    indices=wp.array(np.asarray(o.mesh.faces, np.int32).ravel(), dtype=wp.int32))
                            for o in self.objects]
        self.bank = build_reference_bank(refs, names, self._meshes, hand, 1.0 / self.control_dt,
                                         cfg.ref_contact_dist, cfg.surface_max_dist, self.device)
        if self.strict:
            from .strict import apply_robot_targets

            if not hasattr(corpus, "robot"):
                raise ValueError("task 'strict' tracks robot references: give a RobotCorpus "
                                 "(dexplore.env.strict.load_robot_corpus)")
            self.ref_joint_q = apply_robot_targets(self.bank, corpus.robot, hand, 1.0 / self.control_dt, self.device)
        S = len(self.bank.names)
        rng = np.random.default_rng(cfg.seed)
        order = rng.permutation(S)
        if world_sequences is None:
            world_seq = order[np.arange(n) % S]
            # worlds of one object side by side: the sim merges runs of equal worlds (fast build)
            world_seq = world_seq[np.argsort(self.bank.object_of_seq[world_seq], kind="stable")]
        else:
            world_seq = np.asarray(world_sequences, int)
        if world_seq.shape != (n,) or world_seq.min() < 0 or world_seq.max() >= S:
            raise ValueError(f"world_sequences must be {n} indices into the {S} sequences")
        world_obj = self.bank.object_of_seq[world_seq]
        self.world = HandObjectWorld.build(hand, self.objects, world_obj, sim_cfg)
        self._setup_buffers(world_seq, world_obj)
        self.scopes = ReferenceScopes(self.bank, cfg, self.device)
        if self.obs_noise_on or cfg.action_latency:
            _log.info(f"sim-to-real: observation noise {list(cfg.obs_noise) or 'off'}; action latency "
                      f"{np.bincount(self.latency_np, minlength=cfg.action_latency + 1).tolist()} worlds at 0..{cfg.action_latency} steps")
        self._setup_adr(sim_cfg)
        self._graph = None
        self.use_graph = True
        """On CUDA, capture the step into one graph on its first call and replay it (off: every
        step launches its kernels eagerly, as on CPU, e.g. to time its phases)."""
        self.auto_reset = True
        """Reset done worlds inside the step (training). Evaluation turns it off (before the
        first step: the CUDA graph is captured then) so finished worlds hold their last state."""
        self.reset()

    # ------------------------------------------------------------------ set-up
    def _setup_buffers(self, world_seq: np.ndarray, world_obj: np.ndarray) -> None:
        cfg, w, bank, n = self.cfg, self.world, self.bank, self.cfg.world_count
        hand = self.hand
        S, F = len(bank.names), bank.frames_max
        J, K, B, A = w.finger_count, len(w.keypoint_names), len(w.contact_body_names), w.action_dim
        self.num_envs, self.num_actions = n, A
        with wp.ScopedDevice(self.device):
            i32 = lambda x: wp.array(np.asarray(x, np.int32), dtype=wp.int32)
            f32 = lambda x: wp.array(np.asarray(x, np.float32), dtype=float)
            self.seq, self.frame = i32(world_seq), wp.zeros(n, dtype=wp.int32)
            self.episode_len = wp.zeros(n, dtype=wp.int32)
            kp_specs = {k.name: k for k in hand.tracked_keypoints}
            if list(w.keypoint_names) != list(kp_specs):  # the mapping's robot indices follow the spec's order
                raise ValueError(f"{hand.name}: the world reads keypoints {w.keypoint_names}, the spec tracks {list(kp_specs)}")
            self.kmap = hp.keypoint_map(hand, self.device)
            self.fingertip_cols = [w.keypoint_names.index(k.name) for k in hand.fingertips]
            self.fingertip_mano = [k.mano_index for k in hand.fingertips]
            # views of the world's read-outs with the kernels' dtypes
            self.root_pose = _view(w.wrist_pose, wp.transform, (n,))
            self.obj_pose = _view(w.object_pose, wp.transform, (n,))
            self.obj_vel = _view(w.object_vel, wp.spatial_vector, (n,))
            self.root_vel = _view(w.wrist_vel, wp.spatial_vector, (n,))
            self.body_world_start = w.model.body_world_start[:n]
            self.obj_index = i32(world_obj)
            self.mesh_ids = wp.array([m.id for m in self._meshes], dtype=wp.uint64)
            # D query points: the keypoints (so the mapping's robot indices address D too), then
            # every hand body's joint frame (`hand_points.surface_points`)
            points = hp.surface_points(hand)
            self.surface_point_names = [p.name for p in points]
            local = dict(zip([kp_specs[nm].body for nm in w.keypoint_names], w.layout.keypoint_bodies))
            local.update(zip(w.contact_body_names, w.layout.contact_bodies))
            self.surf_body = i32([local[p.body] for p in points])
            self.surf_offset = wp.array(np.array([p.offset for p in points], np.float32), dtype=wp.vec3)
            P = len(points)
            self.surf_points = wp.zeros((n, P), dtype=wp.vec3)
            self.surf_vec, self.surf_dist = wp.zeros((n, P), dtype=wp.vec3), wp.zeros((n, P), dtype=float)
            self.contact = w.contacts  # (N, B) float32 flags, refreshed by the world's read-outs
            self.prev_action, self.prev_qd = wp.zeros((n, A), dtype=float), wp.zeros((n, J), dtype=float)
            self.policy_action = wp.zeros((n, A), dtype=float)  # what step() was given, clamped
            t = len(dk.REWARD_TERMS)
            weights = np.asarray(cfg.reward_weights, np.float32)
            self.reward_weights, self.reward_lambdas = f32(weights), f32(cfg.reward_lambdas)
            self.reward_terms, self.reward = wp.zeros((n, t), dtype=float), wp.zeros(n, dtype=float)
            self.errors = wp.zeros((n, len(dk.ERROR_TERMS)), dtype=float)
            self.done, self.time_out = wp.zeros(n, dtype=wp.int32), wp.zeros(n, dtype=wp.int32)
            self.criterion = wp.zeros((n, len(dk.TERMINATION_CRITERIA)), dtype=wp.int32)
            self.mismatch = wp.zeros(n, dtype=wp.int32)
            if self.strict:
                from .strict import STRICT_ENABLED

                self.enabled = i32(STRICT_ENABLED)
            else:
                self.enabled = i32([1, 1, 1, 1, 1])
            self.joint_error = wp.zeros(n, dtype=float)  # strict tracker: RMS finger-joint error [rad]
            self.all_worlds = i32(np.ones(n))
            self.no_worlds = i32(np.zeros(n))
            self.horizons = i32(cfg.horizons)
            spec = (hand.num_finger_dofs, hand.num_actions, len(hand.keypoints), len(hand.contact_bodies))
            if (J, A, K, B) != spec:  # the layout below is computed from the spec alone
                raise ValueError(f"{hand.name}: the world has {(J, A, K, B)} finger DoFs, actions, keypoints and "
                                 f"contact bodies; its spec names {spec}")
            self.obs_layout = hp.observation_layout(hand, cfg.horizons, cfg.task)
            self.num_obs = self.obs_layout[-1][1] + self.obs_layout[-1][2]
            self.obs = wp.zeros((n, self.num_obs), dtype=float)
            main = hp.observation_layout(hand, cfg.horizons)
            self.main_obs_dim = main[-1][1] + main[-1][2]
            # the strict task's targets follow the main row: the main kernel writes a view of its columns
            self.main_obs = self.obs[:, :self.main_obs_dim] if self.strict else self.obs
            # sim-to-real options (off: none of this runs, the step is what it was without them)
            std = obs_noise_std(self.obs_layout, cfg.obs_noise)
            self.obs_noise_on = bool(std.any())
            self.obs_noise_std, self.noise_counter = f32(std), wp.zeros(1, dtype=wp.int32)
            self.latency_np = draw_latency(n, cfg.action_latency, cfg.seed)
            self.latency = i32(self.latency_np)
            self.action_history = wp.zeros((n, cfg.action_latency + 1, A), dtype=float)
            # the applied action (the filter's state, what the policy observes and the action-rate
            # reward compares); with a latency the world runs an older one from action_history
            self.applied = wp.zeros((n, A), dtype=float) if cfg.action_latency else w.actions
            # resets: sequence groups (worlds draw among their object's sequences), uniforms
            groups = [np.flatnonzero(bank.object_of_seq == o) for o in range(len(self.objects))]
            self.group_start = i32(np.cumsum([0] + [len(g) for g in groups])[:-1])
            self.group_count = i32([len(g) for g in groups])
            self.group_seqs = i32(np.concatenate(groups))
            self.world_group = i32(world_obj)
            self.rng_counter = wp.zeros(1, dtype=wp.int32)
            self.u_seq, self.u_frame, self.u_cache = (wp.zeros(n, dtype=float) for _ in range(3))
            # start-state cache and reset inputs
            # one slot per (sequence, object-scale bin): row seq * cache_bins + cache_bin[w]
            scales, bin_of_world = np.unique(w.object_scale.numpy(), return_inverse=True)
            self.cache_bins, self.cache_bin = len(scales), i32(bin_of_world.reshape(-1))
            C = S * self.cache_bins
            self.cache_claim, self.cache_valid = wp.zeros((C, F), dtype=wp.int32), wp.zeros((C, F), dtype=wp.int32)
            self.cache_wrist, self.cache_obj = wp.zeros((C, F, 7), dtype=float), wp.zeros((C, F, 7), dtype=float)
            self.cache_objv = wp.zeros((C, F, 6), dtype=float)
            self.cache_wristv = wp.zeros((C, F, 6), dtype=float)  # palm twist (HandObjectWorld.wrist_vel)
            self.cache_scale = wp.zeros((C, F), dtype=float)
            self.cache_fq, self.cache_fqd = wp.zeros((C, F, J), dtype=float), wp.zeros((C, F, J), dtype=float)
            self.cache_action = wp.zeros((C, F, A), dtype=float)  # the applied action (filter state)
            self.r_wrist, self.r_obj = wp.zeros((n, 7), dtype=float), wp.zeros((n, 7), dtype=float)
            self.r_objv, self.r_wristv = wp.zeros((n, 6), dtype=float), wp.zeros((n, 6), dtype=float)
            self.from_cache = wp.zeros(n, dtype=wp.int32)
            # each episode's start frame, and a copy taken before the resets of a step (the log
            # reads the start frames of the episodes that just ended)
            self.start_frame, self.ended_start_frame = wp.zeros(n, dtype=wp.int32), wp.zeros(n, dtype=wp.int32)
            self.r_fq, self.r_fqd = wp.zeros((n, J), dtype=float), wp.zeros((n, J), dtype=float)
            self.r_action = wp.zeros((n, A), dtype=float)  # a cached start's applied action
            lo, hi = w.layout.finger_lower, w.layout.finger_upper
            self.default_fq = f32(np.clip(0.0, lo, hi))
            self.ref_root = f32(bank.root_pose)
            self.ref_obj = f32(bank.obj_pose)
            if self.strict:  # starts on the robot reference (palm and fingers): any frame will do
                valid = np.arange(bank.frames_max)[None, :] < np.asarray(bank.lengths)[:, None]
                self.startable = i32(valid.astype(np.int32))
            else:  # the palm initialization with the fingers at zero: approach frames only
                self.startable = i32(bank.startable)
            self.kappa_cache = f32(cfg.kappa_cache)
            rest = np.array([self.objects[o].rest_height for o in world_obj])
            self.rest_drop = f32((1.0 - w.object_scale.numpy()) * rest)
        tv = lambda a: wp.to_torch(a)
        self._t_obs, self._t_reward = tv(self.obs), tv(self.reward)
        self._t_done, self._t_time_out = tv(self.done), tv(self.time_out)
        self._t_terms, self._t_criterion = tv(self.reward_terms), tv(self.criterion)
        self._t_actions = tv(self.policy_action)
        self._t_frame = tv(self.frame)
        self._t_from_cache = tv(self.from_cache)
        self._t_ended_start = tv(self.ended_start_frame)
        self._t_joint_error = tv(self.joint_error)
        self._t_overflow = w.torch_views()["overflow"]
        self.steps = 0

    def _setup_adr(self, sim_cfg: SimConfig) -> None:
        """Automatic domain randomization (``EnvConfig.adr``): start every world's material at
        the nominal scales; count ended and successful episodes on the device."""
        self.adr_active = bool(self.cfg.adr and sim_cfg.randomize)
        self.adr_widenings = 0
        if not self.adr_active:
            return
        dev = torch.device(self.device)
        self._adr_delta = torch.zeros(2, device=dev)  # (ended, succeeded) since the last sync
        self._adr_total = torch.zeros(2, device=dev)  # since the last ADR decision
        self._t_adr_level = torch.zeros((), device=dev)
        n = self.cfg.world_count
        ones = np.ones(n)
        self.world.set_material(np.ones(n, bool), ones, ones, ones)

    @property
    def adr_level(self) -> float:
        """The ADR level in [0, 1]: ``adr_step`` per widening so far."""
        return min(1.0, self.adr_widenings * self.cfg.adr_step)

    def _adr_rng(self) -> np.random.Generator:
        """The generator of the k-th widening's draws: from (seed, k), so a resumed run draws what
        the uninterrupted one would."""
        return np.random.default_rng([self.cfg.seed, 0xAD4, self.adr_widenings])

    def _adr_update(self) -> None:
        """Fold this iteration's episode counts in; once enough episodes ended, widen the ranges
        if their success rate reached the threshold, and start counting again."""
        cfg = self.cfg
        self._adr_total += self._adr_delta
        self._adr_delta.zero_()
        ended, succeeded = (float(x) for x in self._adr_total.tolist())  # one host sync per iteration
        if ended < (cfg.adr_min_episodes or cfg.world_count):
            return
        self._adr_total.zero_()
        if self.adr_level >= 1.0 or succeeded / ended < cfg.adr_success_threshold:
            return
        self.adr_widenings += 1
        self.world.randomize_material(np.ones(cfg.world_count, bool), level=self.adr_level, rng=self._adr_rng())
        self._t_adr_level.fill_(self.adr_level)

    # ------------------------------------------------------------------ the step
    def _post_physics(self) -> None:
        cfg, w, bank = self.cfg, self.world, self.bank
        n = cfg.world_count
        wp.launch(sk.advance_frame, dim=n, inputs=[self.seq, bank.arrays.length], outputs=[self.frame, self.episode_len])
        self._sense()
        weight_floor = cfg.kinematic_weight_floor if cfg.rse else 1.0  # w/o RSE: uniform kinematic weight
        dk.compute_rewards(self.seq, self.frame, w.keypoints, self.root_pose, self.obj_pose, self.surf_vec,
                           self.contact, self.applied, self.prev_action, w.joint_qd, self.prev_qd, self.control_dt,
                           bank.arrays, self.kmap, self.reward_weights, self.reward_lambdas, self.reward_terms,
                           self.reward, self.errors, dist_scale=cfg.dist_scale, energy_floor=cfg.energy_floor,
                           weight_floor=weight_floor)
        if self.strict:
            dk.joint_tracking_reward(self.seq, self.frame, w.joint_q, self.ref_joint_q, bank.arrays.length,
                                     cfg.strict_joint_weight, cfg.strict_joint_lambda, self.reward, self.joint_error)
        dk.compute_terminations(self.errors, self.seq, self.frame, self.scopes.envelope, bank.arrays, w.diverged,
                                self.enabled, self.mismatch, self.done, self.time_out, self.criterion,
                                contact_patience=cfg.contact_patience)
        self.scopes.record(self.seq, self.frame, self.criterion, self.episode_len, self.done)
        if cfg.start_cache:
            self.cache_claim.zero_()
            wp.launch(sk.cache_good_states, dim=n, inputs=[
                self.done, self.seq, self.frame, self.errors, self.scopes.envelope, cfg.cache_error_fraction,
                self.kappa_cache, w.wrist_pose, w.wrist_vel, w.joint_q, w.joint_qd, w.object_pose, w.object_vel,
                w.object_scale, self.cache_bin, self.cache_bins, self.applied], outputs=[
                self.cache_claim, self.cache_valid, self.cache_scale, self.cache_wrist, self.cache_wristv, self.cache_fq, self.cache_fqd, self.cache_obj,
                self.cache_objv, self.cache_action])
        wp.copy(self.prev_action, self.applied)
        wp.copy(self.prev_qd, w.joint_qd)
        wp.copy(self.ended_start_frame, self.start_frame)
        if self.auto_reset:
            self._reset_masked(self.done)
            self._observe(changed=self.done)  # D of the other worlds is the one just computed
        else:
            self._observe(changed=self.no_worlds)

    def _sense(self, changed: wp.array | None = None) -> None:
        """D at the query points from the current state (only for the ``changed`` worlds when
        given: the BVH query is the costly part); root velocity and C are the world's read-outs."""
        w = self.world
        dk.keypoints_from_bodies(w.state.body_q, self.body_world_start, self.surf_body, self.surf_offset,
                                 self.surf_points)
        dk.surface_vectors(self.surf_points, self.obj_index, self.mesh_ids, self.obj_pose, w.object_scale,
                           self.cfg.surface_max_dist, self.surf_vec, self.surf_dist, mask=changed)

    def _reset_masked(self, mask: wp.array, sample: bool = True, palm_offset: np.ndarray | None = None) -> None:
        """Reset the masked worlds: with ``sample``, a new sequence and a prioritized start frame
        (cached or palm-initialized state); without, the palm initialization at the current
        (sequence, frame) (evaluation). ``palm_offset`` (N, 3) [m] moves each world's start
        palm position (evaluation repeats).

        The reset worlds' contacts C are those of their new state; the others keep their last
        substep's (`HandObjectWorld.reset`), the ones this step's reward and terminations judged,
        so C means the same in training (which resets worlds in nearly every step) and in
        evaluation (which does not)."""
        cfg, w, n = self.cfg, self.world, self.cfg.world_count
        if sample:
            dk.draw_uniforms(self.rng_counter, self.u_seq, seed=cfg.seed)
            dk.draw_uniforms(self.rng_counter, self.u_frame, seed=cfg.seed + 1)
            dk.draw_uniforms(self.rng_counter, self.u_cache, seed=cfg.seed + 2)
            wp.launch(sk.pick_sequences, dim=n, inputs=[mask, self.u_seq, self.world_group, self.group_start,
                                                         self.group_count, self.group_seqs], outputs=[self.seq])
            dk.sample_start_frames(self.seq, self.u_frame, mask, self.scopes.cdf, self.bank.arrays.length, self.frame)
        wp.launch(sk.resolve_start_states, dim=n, inputs=[
            mask, self.seq, self.u_cache, cfg.cache_probability, int(cfg.start_cache and sample), self.startable,
            self.cache_valid, self.ref_root, self.ref_obj, self.default_fq, w.object_scale, self.rest_drop,
            self.cache_bin, self.cache_bins, self.cache_scale, self.cache_wrist, self.cache_wristv, self.cache_fq,
            self.cache_fqd, self.cache_obj, self.cache_objv, self.cache_action], outputs=[
            self.frame, self.episode_len, self.r_wrist, self.r_wristv, self.r_fq, self.r_fqd, self.r_obj, self.r_objv,
            self.from_cache, self.start_frame, self.r_action])
        if self.strict:  # the fingers start at the robot reference's joint angles
            wp.launch(sk.reference_start_fingers, dim=n, inputs=[mask, self.seq, self.frame, self.ref_joint_q,
                                                                 self.bank.arrays.length], outputs=[self.r_fq])
        if palm_offset is not None:
            wp.to_torch(self.r_wrist)[:, :3] += torch.as_tensor(palm_offset, dtype=torch.float32,
                                                                device=torch.device(self.device))
        w.reset(mask, self.r_wrist, self.r_fq, self.r_obj, finger_qd=self.r_fqd, object_vel=self.r_objv,
                wrist_vel=self.r_wristv)
        wp.launch(sk.after_reset, dim=n, inputs=[mask, w.actions, w.joint_qd, self.from_cache, self.r_action],
                  outputs=[self.prev_action, self.prev_qd])
        if cfg.action_latency:
            wp.launch(s2r.fill_history, dim=(n, self.num_actions), inputs=[mask, self.prev_action],
                      outputs=[self.action_history])

    def _observe(self, changed: wp.array | None = None) -> None:
        w = self.world
        self._sense(changed)
        dk.build_observations(w.joint_q, w.joint_qd, self.prev_action, w.keypoints, self.root_pose, self.root_vel,
                              self.obj_pose, self.obj_vel, self.surf_vec, self.contact, self.seq, self.frame,
                              self.bank.arrays, self.kmap, self.horizons, self.main_obs,
                              heading_only=self.cfg.heading_only)
        if self.strict:
            dk.build_strict_observations(self.seq, self.frame, w.joint_q, self.root_pose, self.ref_joint_q,
                                         self.ref_root, self.bank.arrays.length, self.horizons, self.obs,
                                         self.main_obs_dim, heading_only=self.cfg.heading_only)
        if self.obs_noise_on:
            wp.launch(s2r.add_obs_noise, dim=self.obs.shape, inputs=[self.obs_noise_std, self.noise_counter,
                                                                     self.cfg.seed + 3], outputs=[self.obs])
            wp.launch(s2r.advance_counter, dim=1, inputs=[self.noise_counter])

    def _simulate_step(self) -> None:
        w = self.world
        wp.launch(sk.smooth_actions, dim=w.actions.shape, inputs=[self.policy_action, self.prev_action,
                  float(self.cfg.action_smoothing)], outputs=[self.applied])
        if self.cfg.action_latency:
            wp.launch(s2r.delay_actions, dim=w.actions.shape, inputs=[self.applied, self.latency],
                      outputs=[self.action_history, w.actions])
        w._simulate()
        self._post_physics()

    @contextmanager
    def _on_device(self):
        """Warp work ordered with torch's: Warp runs on its own CUDA stream, so it first waits for
        what torch queued (the actions, counters the learner reduced) and torch then waits for
        Warp (obs, rewards). Events only: no host synchronization."""
        with wp.ScopedDevice(self.device):
            if self._cuda:
                ts, ws, ev_torch, ev_warp = self._streams()
                ws.wait_event(ts.record_event(ev_torch))
                yield
                ts.wait_event(ws.record_event(ev_warp))
            else:
                yield

    def _streams(self):
        """(torch's current stream as a Warp stream, Warp's stream, two reusable events); made
        once per torch stream, so a step creates no CUDA objects."""
        cur = torch.cuda.current_stream(torch.device(self.device))
        cached = getattr(self, "_stream_cache", None)
        if cached is None or cached[0] != cur.cuda_stream:
            ts = wp.stream_from_torch(cur)
            cached = (cur.cuda_stream, ts, wp.get_stream(self.device), wp.Event(self.device), wp.Event(self.device))
            self._stream_cache = cached
        return cached[1:]

    # ------------------------------------------------------------------ VecEnv
    def reset(self) -> torch.Tensor:
        """Reset every world (new sequence and start frame) and return the observations (N, num_obs)."""
        with self._on_device():
            self.done.zero_()
            self.mismatch.zero_()
            self._reset_masked(self.all_worlds)
            self._observe()
        return self._t_obs

    def reset_for_evaluation(self, world_sequences: np.ndarray, palm_offset: np.ndarray | None = None) -> torch.Tensor:
        """Every world starts its given sequence at frame 0 with the palm initialization, its palm
        moved by ``palm_offset`` (N, 3) [m] when given; resets inside the step and early
        terminations are switched off (the metrics judge success)."""
        seqs = np.asarray(world_sequences, np.int32)
        if seqs.shape != (self.num_envs,):
            raise ValueError(f"world_sequences must have shape ({self.num_envs},)")
        if palm_offset is not None and np.shape(palm_offset) != (self.num_envs, 3):
            raise ValueError(f"palm_offset must have shape ({self.num_envs}, 3), got {np.shape(palm_offset)}")
        self.auto_reset = False
        self._graph = None  # a graph captured with auto-reset on would go on resetting
        with self._on_device():
            self.seq.assign(seqs)
            self.frame.zero_()
            self.enabled.zero_()
            self.done.zero_()
            self.mismatch.zero_()
            self._reset_masked(self.all_worlds, sample=False, palm_offset=palm_offset)
            self._observe()
        return self._t_obs

    def step(self, actions: torch.Tensor):
        """Apply ``actions`` (N, num_actions) in [-1, 1]; returns (obs, reward, done, extras)."""
        self._t_actions.copy_(actions.clamp(-1.0, 1.0))
        with self._on_device():
            if self._cuda and self.use_graph:
                if self._graph is None:
                    self._simulate_step()  # warm-up: compile kernels and allocate outside capture
                    with wp.ScopedCapture() as cap:
                        self._simulate_step()
                    self._graph = cap.graph
                else:
                    wp.capture_launch(self._graph)
            else:
                self._simulate_step()
        self.steps += 1
        self.scopes.pending_steps += 1
        return self._t_obs, self._t_reward, self._t_done.bool(), {"time_outs": self._t_time_out.bool(),
                                                                   "log": self._log()}

    def _log(self) -> dict[str, torch.Tensor]:
        done = self._t_done.to(torch.float32)
        n_done = done.sum()
        denom = n_done.clamp(min=1.0)
        crit = self._t_criterion.to(torch.float32)
        log = {f"Episode_Reward/{t}": v for t, v in zip(dk.REWARD_TERMS, self._t_terms.mean(0).unbind())}
        rates = (crit * done[:, None]).sum(0) / denom
        log.update({f"Episode_Termination/{c}": v for c, v in zip(dk.TERMINATION_CRITERIA, rates.unbind())})
        nan = torch.full_like(n_done, float("nan"))

        def share_of_ended(flag: torch.Tensor, among: torch.Tensor = done) -> torch.Tensor:
            """Share of the worlds that ended (and were reset) this step, or of those of them in
            ``among``, with ``flag`` set; NaN if there are none."""
            count = among.sum()
            return torch.where(count > 0, (flag.to(torch.float32) * among).sum() / count.clamp(min=1.0), nan)

        # episodes that reached their sequence's end without failing, among those that ended
        log["success_rate"] = share_of_ended(self._t_time_out)
        # the same among the episodes that started at frame 0, as dexplore-eval's rollouts do
        log["success_from_frame_0"] = share_of_ended(self._t_time_out,
                                                     among=done * (self._t_ended_start == 0).to(torch.float32))
        log["diverged_worlds"] = crit[:, dk.TERMINATION_CRITERIA.index("diverged")].sum()
        # worlds whose contacts or constraint rows MuJoCo Warp dropped in this step's substeps
        log["overflow_worlds"] = (self._t_overflow != 0).sum().to(torch.float32)
        log["mean_frame"] = self._t_frame.to(torch.float32).mean()
        # resets of this step that started from a cached rollout state
        log["start_from_cache"] = share_of_ended(self._t_from_cache)
        if self.strict:
            log["strict_joint_error"] = self._t_joint_error.mean()
        if self.adr_active:
            self._adr_delta += torch.stack((n_done, (self._t_time_out.to(torch.float32) * done).sum()))
            log["adr_level"] = self._t_adr_level
        return log

    def frame_tensor(self) -> torch.Tensor:
        """Each world's current reference frame (N,) int32: a zero-copy view, made once."""
        return self._t_frame

    # ------------------------------------------------------------------ RSE hooks
    def scope_counters(self) -> list[torch.Tensor]:
        """Visit/failure count increments since the last sync (torch views), summed across ranks;
        with ADR, also the (ended, succeeded) episode counts since the last sync."""
        return self.scopes.delta_tensors() + ([self._adr_delta] if self.adr_active else [])

    def on_scope_counters_synced(self) -> None:
        """Fold the (merged) increments into the counts and update envelopes and start weights;
        with ADR, make its decision."""
        with self._on_device():
            self.scopes.fold_and_update()
        if self.adr_active:
            self._adr_update()

    def state_dict(self) -> dict:
        state = {"scopes": self.scopes.state_dict(),
                 "cache": {name: wp.to_torch(getattr(self, f"cache_{name}")).cpu().clone()
                           for name in _CACHE_FIELDS}}
        if self.adr_active:
            rnd = self.world.randomization
            state["adr"] = {"widenings": torch.tensor(self.adr_widenings),
                            "counts": (self._adr_total + self._adr_delta).cpu().clone(),
                            "material": torch.as_tensor(np.stack([rnd.friction_scale, rnd.restitution_scale,
                                                                  rnd.density_scale]))}
        return state

    def load_state_dict(self, state: dict) -> None:
        adr = state.get("adr") if self.adr_active else None
        if adr is not None and tuple(adr["material"].shape) != (3, self.cfg.world_count):
            raise ValueError(f"checkpoint ADR material has shape {tuple(adr['material'].shape)}, this env needs "
                             f"(3, {self.cfg.world_count})")  # checked before anything is loaded
        with self._on_device():
            self.scopes.load_state_dict(state["scopes"])
            cache = state["cache"]
            missing = [k for k in _CACHE_FIELDS if k not in cache]
            if missing:
                # a checkpoint whose cache lacks fields (the applied action, the palm twist): its
                # slots would restart the action filter or the wrist from zeros, so the cache
                # starts empty and refills from the rollouts within a few iterations
                cache = {k: (torch.zeros_like(v) if k == "valid" else v) for k, v in cache.items()}
                for name in missing:
                    wp.to_torch(getattr(self, f"cache_{name}")).zero_()
            for name, value in cache.items():
                dst = wp.to_torch(getattr(self, f"cache_{name}"))
                if tuple(dst.shape) != tuple(value.shape):
                    raise ValueError(f"checkpoint start cache {name!r} has shape {tuple(value.shape)}, "
                                     f"this env needs {tuple(dst.shape)} (a different corpus, hand or object-scale binning, "
                                     f"or a checkpoint from before the cache kept one slot per scale bin)")
                dst.copy_(value.to(dst.device))
        if adr is not None:
            self.adr_widenings = int(adr["widenings"])
            self._adr_total.copy_(adr["counts"].to(self._adr_total.device))
            self._adr_delta.zero_()
            self._t_adr_level.fill_(self.adr_level)
            self.world.set_material(np.ones(self.cfg.world_count, bool), *adr["material"].numpy())
