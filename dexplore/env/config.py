"""Configuration of the tracking task (frozen dataclass; tyro reads field docstrings as --help)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from dexplore_kernels import REWARD_TERMS

__all__ = ["EnvConfig", "EnvConfigError"]


class EnvConfigError(ValueError):
    """An `EnvConfig` field is out of range or inconsistent."""


@dataclass(frozen=True)
class EnvConfig:
    """The vectorized reference-tracking task (Dexplore Sec. 3.1).

    Reward term order (``reward_weights`` / ``reward_lambdas``): hand_keypoints,
    hand_rotation, object_position, object_rotation, surface_vectors, contacts, action_rate,
    joint_velocity, joint_acceleration (``dexplore_kernels.REWARD_TERMS``). Each term is
    ``exp(-s * lambda * x)`` with x the squared error (see ``dexplore_kernels.rewards``).

    Envelope order (``kappa_*``): allowed errors of criteria I-V: mapped-keypoint RMS [m],
    object position [m], object rotation [rad], surface-vector RMS [m], mismatched contact pairs
    [count] (V fires after ``contact_patience`` consecutive steps with more mismatches than this).
    ``kappa_cache`` has the first four only.
    """

    hand: str = "inspire"
    """Robot hand: "inspire", "allegro", or a path to a hand spec file (TOML/YAML)."""
    world_count: int = 4096
    """Number of parallel worlds."""
    device: str = "auto"
    """"auto" (cuda:0 when CUDA is present, else cpu), "cpu" or "cuda:N"."""
    seed: int = 0
    """Seed of world assignment, start sampling and domain randomization."""
    rse: bool = True
    """Reference-scoped exploration: adaptive envelopes, distance-scaled kinematic weights and
    prioritized starts. --no-rse is the paper's ablation: fixed envelopes (kappa_fixed),
    uniform kinematic weights and uniform start frames."""

    horizons: tuple[int, ...] = (1, 2, 4, 8)
    """Goal horizon K: reference frames ahead shown to the policy."""
    reward_weights: tuple[float, ...] = (0.2, 0.1, 0.2, 0.1, 0.1, 0.1, 0.07, 0.07, 0.06)
    """Weight of each reward term (0 switches a term off); they sum to 1."""
    reward_lambdas: tuple[float, ...] = (400.0, 4.0, 400.0, 4.0, 100.0, 2.0, 2.0, 0.05, 5e-4)
    """lambda of each reward term; e.g. 400 gives exp(-1) at a 5 cm keypoint error."""
    dist_scale: float = 0.20
    """D at which the kinematic weight w(D) = min(1, D / dist_scale) reaches 1 [m] (paper: 0.20)."""
    energy_floor: float = 0.1
    """Energy-term scale far from the object (1 near it): inversely proportional to w(D)."""
    kinematic_weight_floor: float = 0.0
    """Lower bound of the kinematic weight with RSE, w = max(floor, min(1, D / dist_scale)), in
    [0, 1]: 0 is the paper's weight; 1 is the uniform weight of --no-rse (whatever this is set
    to, --no-rse uses 1). The energy terms follow w as without a floor. Between the two: w(D) is
    under 0.05 on 66 % of the bundled train frames, since D is the closest of the human's 21
    keypoints, so with the paper's weight the hand's tracking counts for nothing while the
    human touches the object. In the 2026-12-13 H100 runs the RSE policies then grasped thin
    objects 3-5 cm wider than the human and lost them, and picked up plates with a grasp of
    their own, while the w/o-RSE policy closed as the human does and dropped the plates
    (experiments/results/h100-2026-12-13-norse-second-seed/)."""

    kappa_init: tuple[float, float, float, float, float] = (0.12, 0.10, 1.2, 0.25, 4.0)
    """Initial (widest) envelopes of criteria I-V. Each is capped where evaluation has a limit
    (``dexplore.eval.SuccessCriteria``): an envelope wider than that lets training count a rollout
    as a success that evaluation fails. So the keypoints (I) start at evaluation's fingertip limit,
    12 cm (a close bound, not an equal one: criterion I is the RMS error over all mapped keypoints,
    wrist included, evaluation's the mean fingertip error, so a hand with every fingertip 13 cm off
    and the wrist on the reference passes I and fails evaluation); the object (II, III) at 10 cm
    and 1.2 rad; D (IV) and contacts (V), which evaluation does not judge, are wide (25 cm, four pairs): that is where the policy may leave the reference.
    With the object at 0.30 m and 3.2 rad, about 76 % of rollouts failing kept its envelope at
    22-25 cm, wider than the references lift (10-20 cm): a 420-s H100 run reached 32 % training
    success while evaluation left the objects on the table (2.8 %;
    experiments/results/h100-2026-12-12-solo-420s/). With the keypoints at 0.25 m (the default until 2026-12-12), 31 of
    68 failed train-split evaluation rollouts of two RSE policies ended on the fingertip limit
    (alone or with another), against 3 of 31 for the w/o-RSE policy, whose fixed envelope is 12 cm
    (experiments/results/h100-2026-12-12-rse-vs-norse/, replayed on the CPU). RSE's kinematic weight w(D)
    is under 0.05 on two thirds of the corpus' frames (near the object), so there only this
    envelope keeps the fingers near the human's."""
    kappa_min: tuple[float, float, float, float, float] = (0.08, 0.05, 0.5, 0.08, 1.0)
    """Floor of the adaptive envelopes. kappa = kappa_init * N_fail / N_total, N counted over the
    rollouts that visited a frame, so a frame that rollouts pass without failing sits at this
    floor: it must lie above what the robot can achieve at all. The keypoint and D floors allow for
    the embodiment gap (the Inspire's neutral hand is ~3.5 cm RMS from a MANO hand's keypoints
    with the palms aligned); the object floor allows for the paper's ~4 cm tracking error. The
    contact floor tolerates one mismatched pair (robot and human contact patterns never agree
    exactly)."""
    kappa_fixed: tuple[float, float, float, float, float] = (0.12, 0.08, 1.0, 0.12, 1.0)
    """Envelopes of the w/o-RSE ablation (fixed for the whole run)."""
    kappa_cache: tuple[float, float, float, float] = (0.07, 0.04, 0.5, 0.07)
    """A state is cached as a start only when each error of criteria I-IV is also below this
    (absolute) bound."""
    scope_decay: float = 0.99
    """Decay of the failure/visit counts per ``scope_update_interval`` control steps (old
    statistics fade); an update after k steps decays them by ``scope_decay ** (k / interval)``."""
    scope_min_visits: float = 20.0
    """Frames with fewer (decayed) finished rollouts through them keep kappa_init."""
    scope_rollout_window: int = 0
    """A finished rollout counts (as N_total, and N_fail if it failed) at the frames it visited:
    all of them (0, the paper's reading), or only its last this-many frames."""
    scope_update_interval: int = 24
    """Control steps over which the counts decay once by ``scope_decay``. The envelopes update
    once per PPO rollout (after the runner syncs the counts); with the default rollout of 24
    steps that is one ``scope_decay`` per update, and a rollout of 12 steps decays by
    sqrt(scope_decay) per update, so the counts fade at the same rate per control step."""
    scope_failure_ratio: Literal["per_criterion", "any"] = "any"
    """Which failed rollouts widen an envelope: "per_criterion", criterion c's envelope from the
    share of rollouts through the frame that ended by c (a literal reading of the paper: "for each
    termination criterion kappa ... the ratio of failed rollouts"); "any" (the default), every
    envelope from the share that ended by any criterion, so a frame that fails on the object
    keeps the contact and hand envelopes wide too. Why "any": per criterion, the contact
    envelopes of frames that fail on the object tightened and contact terminations doubled
    (0.23 against 0.10 of episodes), and RSE seed 1 reached 0.3 % training success by iteration
    188 against 9.1 % with "any" (H100, ``docs/research/2026-12-21-h100-do-the-new-learner-and-scope-defaults-learn-faster.md``)."""
    contact_patience: int = 10
    """Criterion V fires after this many consecutive control steps of contact mismatch."""
    ref_contact_dist: float = 0.015
    """A reference keypoint is in contact (C_hat) within this distance of the surface [m]."""
    contact_force_threshold: float = 0.0
    """Unused by the MuJoCo-contact read-out (contacts come from signed distances); kept 0."""
    surface_max_dist: float = 0.5
    """Search radius of the nearest-surface queries [m]; a point with no surface within it reports
    this distance and a vector of this length toward the object's origin."""

    start_cache: bool = True
    """Cache good rollout states per reference frame and reuse them as episode starts."""
    cache_probability: float = 0.8
    """Probability that a reset at a frame with a cached state starts from it."""
    cache_error_fraction: float = 0.5
    """A state is cached when every error is below this fraction of its envelope (and below
    kappa_cache)."""
    prioritized: bool = True
    """Sample start frames toward frames that fail often (RSE counters)."""
    priority_uniform_mix: float = 0.1
    """Share of the uniform distribution mixed into the prioritized start distribution."""
    first_frame_starts: float = 0.3
    """Share of resets that start at frame 0 with the palm initialization, where evaluation starts
    (with or without RSE); the rest follow the (prioritized or uniform) start distribution."""
    action_smoothing: float = 0.5
    """Weight of the policy's new action in the applied one: applied = a * policy action +
    (1 - a) * previous applied action, an exponential moving average of the PD-target actions
    (IsaacGymEnvs' ``actionsMovingAverage``); 1 applies the policy's action as it is (the
    behaviour of runs made before the field existed, whose configs lack it). The policy observes the
    previous applied action (``prev_action``) and the action-rate reward compares applied
    actions, so the filter's state is part of what the policy sees. Without it, the mean actions
    of a trained policy often flip sign from one control step to the next (finger targets by up
    to +-0.6 of their range) and a held object turns in the hand by 0.09 rad per step on average;
    trained with 0.5, 0.04 rad (experiments/results/h100-2026-12-13-action-smoothing/). One 420-s H100 RSE run
    with 0.5 evaluated at 33.3 % on the train split, against 11.1 % for the RSE runs before it."""
    adr: bool = False
    """Automatic domain randomization of the object's friction, restitution and density (the
    paper's table: "controlled by automatic domain randomization during learning progression"):
    their ranges start at the nominal value (every scale 1) and widen by ``adr_step`` of
    SimConfig's ranges each time the success rate of the training episodes that ended since the
    last decision reaches ``adr_success_threshold`` (decisions are made once at least
    ``adr_min_episodes`` episodes have ended; the count then starts again). A widening re-draws
    every world's material from the new ranges (host-side, between PPO iterations; the worlds
    keep their episodes). Off (the default): the full ranges from the first iteration. With
    ``SimConfig.randomize`` off, as in evaluation, it does nothing. Shape scale is frozen when the
    world is built and is not part of it (see ``SimConfig.shape_scale``)."""
    adr_step: float = 0.1
    """Share of the full ranges added per ADR widening (ADR reaches the full ranges after 1 / step
    widenings)."""
    adr_success_threshold: float = 0.5
    """Training success rate (episodes reaching the sequence end, among those that ended) at which
    ADR widens the ranges."""
    adr_min_episodes: int = 0
    """Ended episodes an ADR decision needs (0: ``world_count``)."""
    obs_noise: tuple[str, ...] = ()
    """Sim-to-real: Gaussian noise added to the observations the policy (and critic) sees, every
    step, as ``BLOCK=STD`` items in the block's units (``dexplore_kernels.observation_layout``
    names, e.g. ``joint_pos=0.01`` [rad], ``obj_pos=0.005`` [m]; a goal block name without its
    ``goal{j}/`` prefix, e.g. ``kp_delta=0.005``, sets it for every horizon). Empty (the default):
    no noise."""
    action_latency: int = 0
    """Sim-to-real: the most control steps (0-2) by which the world receives the applied action
    late; each world's latency is drawn uniformly from 0..action_latency when the env is built
    (from the seed). The policy still observes and is filtered on the action it chose; the world
    runs the one from ``latency`` steps before. 0 (the default): none."""
    heading_only: bool = False
    """Canonicalize observations by the root heading only (default: full root rotation)."""
    object_mesh_repair: Literal["none", "fill", "hull"] = "none"
    """What the env does with a user object mesh that is not watertight (scans, CAD exports):
    "none" refuse it (one line naming the file), "fill" fill its holes (small holes only), "hull"
    use its convex hull (always closed; a concave object's hollows fill in)
    (``dexplore.assets.meshes.load_mesh``)."""
    mirror_references: bool = False
    """Mirror references of the other hand onto the robot hand's side (keypoints, rotations, object
    pose and mesh; ``dexplore.env.handedness``). Off: such a reference is refused."""

    task: Literal["dexplore", "strict"] = "dexplore"
    """"dexplore": track a human reference (the paper's method, with or without RSE). "strict": the
    DexTrack-style strict tracker of Table 1's baselines (``dexplore.env.strict``): track a robot
    reference (``dexplore/data/ROBOT_FORMAT.md``: the corpus is a folder of them) with joint, wrist
    and object targets, terminating at the fixed ``strict_thresholds``, without scopes (no RSE
    envelopes, no start cache, uniform start frames, uniform kinematic weight, no D or C terms)."""
    strict_thresholds: tuple[float, float, float] = (0.05, 0.05, 0.6)
    """Strict tracker: fixed termination thresholds on the keypoint RMS error against the robot
    reference's keypoints [m] (wrist and mapping M: the wrist and finger targets in Cartesian
    space), the object position [m] and the object rotation [rad]."""
    strict_joint_weight: float = 0.2
    """Strict tracker: weight of the joint-angle term ``exp(-lambda * e_q^2)`` added to the reward
    (e_q: RMS finger-joint error against the robot reference [rad])."""
    strict_joint_lambda: float = 10.0
    """Strict tracker: lambda of the joint-angle term (10: exp(-1) at 0.32 rad RMS)."""

    def validate(self) -> "EnvConfig":
        def need(ok: bool, msg: str) -> None:
            if not ok:
                raise EnvConfigError(f"EnvConfig: {msg}")

        t = len(REWARD_TERMS)
        need(self.world_count >= 1, f"world_count must be >= 1, got {self.world_count}")
        need(self.seed >= 0, f"seed must be >= 0, got {self.seed}")  # numpy's and Warp's generators take no negative seed
        need(self.device in ("auto", "cpu") or self.device.startswith("cuda"),
             f"device must be auto, cpu or cuda:N, got {self.device!r}")
        need(len(self.horizons) >= 1 and all(int(k) >= 1 for k in self.horizons), "horizons must be >= 1")
        need(len(self.reward_weights) == t and len(self.reward_lambdas) == t,
             f"reward_weights and reward_lambdas need {t} values ({', '.join(REWARD_TERMS)})")
        need(all(w >= 0 for w in self.reward_weights) and sum(self.reward_weights) > 0,
             "reward_weights must be >= 0 and not all 0")
        need(all(x >= 0 for x in self.reward_lambdas), "reward_lambdas must be >= 0")
        for name, count in (("kappa_init", 5), ("kappa_min", 5), ("kappa_fixed", 5), ("kappa_cache", 4)):
            need(len(getattr(self, name)) == count and all(k > 0 for k in getattr(self, name)),
                 f"{name} needs {count} positive values, got {tuple(getattr(self, name))}")
        need(all(lo <= hi for lo, hi in zip(self.kappa_min, self.kappa_init)), "kappa_min must be <= kappa_init")
        need(0 < self.scope_decay <= 1, "scope_decay must be in (0, 1]")
        need(self.scope_update_interval >= 1, "scope_update_interval must be >= 1")
        need(self.scope_rollout_window >= 0, "scope_rollout_window must be >= 0 (0: the whole rollout)")
        need(self.object_mesh_repair in ("none", "fill", "hull"),
             f"object_mesh_repair must be 'none', 'fill' or 'hull', got {self.object_mesh_repair!r}")
        need(self.scope_failure_ratio in ("per_criterion", "any"),
             f"scope_failure_ratio must be 'per_criterion' or 'any', got {self.scope_failure_ratio!r}")
        need(self.contact_patience >= 1, "contact_patience must be >= 1")
        need(self.dist_scale > 0 and 0 < self.energy_floor <= 1, "dist_scale > 0 and energy_floor in (0, 1]")
        need(0 <= self.kinematic_weight_floor <= 1,
             f"kinematic_weight_floor must be in [0, 1], got {self.kinematic_weight_floor}")
        need(0 <= self.cache_probability <= 1 and 0 < self.cache_error_fraction <= 1,
             "cache_probability in [0, 1] and cache_error_fraction in (0, 1]")
        need(0 <= self.priority_uniform_mix <= 1, "priority_uniform_mix must be in [0, 1]")
        need(0 <= self.first_frame_starts <= 1, "first_frame_starts must be in [0, 1]")
        need(0 < self.action_smoothing <= 1, f"action_smoothing must be in (0, 1], got {self.action_smoothing}")
        need(0 < self.adr_step <= 1, f"adr_step must be in (0, 1], got {self.adr_step}")
        need(0 < self.adr_success_threshold <= 1, f"adr_success_threshold must be in (0, 1], got {self.adr_success_threshold}")
        need(self.adr_min_episodes >= 0, f"adr_min_episodes must be >= 0 (0: world_count), got {self.adr_min_episodes}")
        need(0 <= self.action_latency <= 2, f"action_latency must be 0, 1 or 2 control steps, got {self.action_latency}")
        for item in self.obs_noise:
            name, _, std = str(item).partition("=")
            try:
                ok = bool(name) and float(std) >= 0
            except ValueError:
                ok = False
            need(ok, f"obs_noise items are BLOCK=STD with STD >= 0, got {item!r}")
        need(self.surface_max_dist > 0 and self.ref_contact_dist > 0, "distances must be > 0")
        need(self.task in ("dexplore", "strict"), f"task must be 'dexplore' or 'strict', got {self.task!r}")
        need(len(self.strict_thresholds) == 3 and all(t > 0 for t in self.strict_thresholds),
             f"strict_thresholds needs 3 positive values, got {tuple(self.strict_thresholds)}")
        need(self.strict_joint_weight >= 0 and self.strict_joint_lambda >= 0,
             "strict_joint_weight and strict_joint_lambda must be >= 0")
        return self
