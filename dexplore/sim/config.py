"""Simulation configuration: one frozen dataclass, validated before anything is built."""

from __future__ import annotations

from dataclasses import dataclass, fields


COLLISION_FILTERS = ("none", "palm_table", "hand_table")
"""The values of `SimConfig.collision_filter` (`dexplore.sim.collision_filter` says what each removes)."""
HULL_RULES = ("pinned", "shape")
"""The values of `SimConfig.hull_rule` (`dexplore.assets.hull_rule` says what "shape" picks)."""
RESET_COLLISIONS = ("reset_worlds", "every_world")
"""The values of `SimConfig.reset_collision`."""


class SimConfigError(ValueError):
    """A `SimConfig` field is out of range or inconsistent."""


@dataclass(frozen=True)
class SimConfig:
    """Everything that shapes the Newton hand-object world.

    Timing: one `HandObjectWorld.step()` is one control step of `control_dt` seconds, made of
    `substeps` MuJoCo steps of `control_dt / substeps` seconds each. The paper (Isaac Gym table)
    uses sim dt 1/60 s with 8 PhysX substeps and control at 1/30 s, i.e. a physics dt of
    1/480 s (16 solver steps per control step). PhysX TGS substeps are not MuJoCo steps; with
    MuJoCo's implicit integrator 8 steps per control step (dt = 1/240 s) is our default and
    `substeps=16` reproduces the paper's physics dt exactly.
    """

    world_count: int
    """Number of parallel worlds N."""
    device: str = "cpu"
    """Warp device: "cpu" or "cuda:N"."""
    seed: int = 0
    """Seed of the domain-randomization generator (numpy `default_rng(seed)`)."""

    # --- timing -------------------------------------------------------------------------
    control_dt: float = 1.0 / 30.0
    """Control period [s]: one `step()`."""
    substeps: int = 8
    """MuJoCo steps per control step; physics dt = control_dt / substeps."""

    # --- solver (SolverMuJoCo / MuJoCo Warp) ---------------------------------------------
    solver: str = "newton"
    """MuJoCo constraint solver: "newton" or "cg"."""
    integrator: str = "implicitfast"
    """MuJoCo integrator: "implicitfast", "euler", "implicit"."""
    iterations: int = 20
    """Constraint-solver iterations per physics step."""
    ls_iterations: int = 10
    """Line-search iterations per solver iteration."""
    tolerance: float = 0.0
    """Constraint-solver tolerance: a world stops iterating once its cost improves by less than
    this (relative), and on CUDA the solve ends when every world has; 0 (default): MuJoCo's
    1e-8, which MuJoCo Warp raises to 1e-6 (float32)."""
    ls_tolerance: float = 0.0
    """Line-search tolerance (relative); 0 (default): MuJoCo's 0.01."""
    cone: str = "elliptic"
    """Friction cone: "elliptic" (less slip in grasps) or "pyramidal"."""
    impratio: float = 10.0
    """Frictional-to-normal impedance ratio (>1 reduces slip; only meaningful with elliptic)."""
    njmax: int = 400
    """Constraint rows per world (contacts x cone rows + joint limits)."""
    nconmax: int = 96
    """Contacts per world (MuJoCo Warp's pool is nconmax * world_count)."""
    capacity_file: str = ""
    """A peak-count measurement (JSON of ``experiments/measure_capacity.py``, see
    `dexplore.sim.peak_counts`); when given, `nconmax` and `njmax` are replaced at build by its
    peaks times (1 + `capacity_margin`). Empty (default): `nconmax` and `njmax` as set."""
    capacity_margin: float = 0.25
    """Head-room over the measured peaks when `capacity_file` sizes the buffers."""
    multiccd: bool = True
    """MuJoCo multi-point convex collision: several contacts per flat hull-table / hull-box
    pair instead of one (a box on one contact point rocks and sinks)."""
    contact_gap: float = 0.001
    """Newton `rigid_gap` [m]: contacts are generated within this distance. Newton's default
    (0.1 m) overflows nconmax with 20 hulls (cookbook section 2). 1 mm since 2026-12-14 (was
    5 mm): contacts inside the gap carry no force, and trained policies play their evaluation
    rollouts identically with either (`experiments/results/h200-2026-12-14-rse-to-1260s/gap1_repeats4/`),
    while MuJoCo Warp carries a third fewer contacts and late training runs 1.11x faster
    (`bench_train/` there, H200)."""

    collision_filter: str = "none"
    """Contact pairs removed at build (`dexplore.sim.collision_filter`): "none", "palm_table"
    (the palm's shapes against the table) or "hand_table" (every hand shape against the
    table). Each is a task change (every hand shape can reach the table), to be checked with
    ``dexplore-eval --sim collision_filter=...`` before use."""

    reset_collision: str = "reset_worlds"
    """Which worlds the collision pass after a reset collides (`HandObjectWorld.reset`):
    "reset_worlds" (default) moves the other worlds' moving geoms out of every broad-phase pair
    for the pass, so MuJoCo Warp's narrow phase runs for the reset worlds alone; "every_world"
    collides all. The reset worlds' contacts are the same either way and the others keep their
    last substep's, so the choice changes no observation, only the pass's cost."""

    wrist_armature: float = 0.01
    """Armature [kg m^2] added to the three wrist hinges (at least this much). The rx-ry-rz
    chain is singular at ry = +-pi/2 (rx and rz axes align); without armature MuJoCo's mass
    matrix is then singular and the world turns NaN in one step."""

    # --- object collision geometry -------------------------------------------------------------
    hull_rule: str = "pinned"
    """Which convex hulls collide: "pinned" (default: each object's own, the shipped library
    hulls, bit-identical on every install) or "shape" (chosen per object from its shape by the
    rule of `dexplore.assets.hull_rule`, with the three parameters below). "shape" changes
    the physics of the objects it re-hulls: check it with ``dexplore-eval --sim hull_rule=shape``."""
    hull_convex_solidity: float = 0.95
    """With hull_rule "shape": one hull for an object whose mesh volume / convex-hull volume is at least this."""
    hull_tolerance: float = 0.0
    """With hull_rule "shape": CoACD concavity tolerance [m] for the other objects; 0 keeps their own hulls."""
    hull_max: int = 20
    """With hull_rule "shape" and hull_tolerance > 0: at most this many hulls per object."""

    # --- object material (paper table) ----------------------------------------------------
    friction: float = 0.9
    """Object sliding friction. The object's geoms get MuJoCo priority 1, so every contact
    with the object uses this value (x the per-world scale) instead of max(hand, object)."""
    restitution: float = 0.7
    """Object coefficient of restitution. MuJoCo contacts are soft springs with no
    restitution coefficient; we map e to the damping ratio of the contact spring,
    zeta = -ln(e) / sqrt(pi^2 + ln(e)^2) (the ratio whose free damped oscillation loses
    velocity by the factor e per half period), floored at `min_damping_ratio`, on the object's
    geoms, with time constant `contact_timeconst`. Set `restitution_to_damping=False` to keep
    MuJoCo's critically damped default (zeta = 1, no bounce)."""
    restitution_to_damping: bool = False
    min_damping_ratio: float = 0.05
    contact_timeconst: float = 0.02
    """MuJoCo solref time constant [s] of object contacts (MuJoCo default 0.02; must stay
    >= 2 physics dt)."""
    density: float = 50.0
    """Object density [kg/m^3]. Isaac Gym takes density in kg/m^3, so the paper's 50 means a
    light object (a 6 cm cube: 10.8 g); mass = density x hull volume x density scale."""

    # --- domain randomization (paper table) ----------------------------------------------
    randomize: bool = True
    """Sample per-world object material and size at build (off: every scale is 1)."""
    friction_scale: tuple[float, float] = (0.7, 1.1)
    restitution_scale: tuple[float, float] = (0.7, 1.1)
    density_scale: tuple[float, float] = (0.5, 2.0)
    shape_scale: tuple[float, float] = (1.0, 1.0)
    """Uniform linear scale of the object's hulls, applied at build (shape scale is frozen
    at finalize). The paper's U(0.8^3, 1) (read as a linear factor: ``(0.512, 1.0)``) is
    the range its *automatic* domain randomization reaches "during learning progression";
    ADR starts at the nominal value, and a frozen scale cannot widen within a run, so the
    default is ADR's start, the scale 1 that ``dexplore-eval`` plays. Sampling the whole range
    from the first iteration (our default until 2026-12-12: bin centres 0.54-0.97, so no world
    trained on the evaluated object) did worse on one H100 at equal time: 0.1 % against 2.0 %
    training success after 180 s. Given 420 s, the scale-1 run evaluated at 11.1 % on the
    train split (experiments/results/h100-2026-12-12-shape-scale/)."""
    shape_scale_bins: int = 8
    """Sampled shape scales are snapped to this many bin centres over `shape_scale`. Each
    distinct (object, scale) is one set of MuJoCo meshes, so unbinned scales at 16384 worlds
    would compile 16384 x 20 meshes."""

    # --- sim-to-real randomization of the hand (off by default) ----------------------------
    pd_gain_scale: tuple[float, float] = (1.0, 1.0)
    """Each world's hand PD gains (stiffness and damping of every wrist and finger DOF) times one
    factor drawn uniformly from this range when the world is built (its own random stream, so
    it changes no other draw); (1, 1), the default: the hand's own gains. Independent of
    ``randomize`` (evaluation turns that off and keeps this)."""
    effort_limit_scale: tuple[float, float] = (1.0, 1.0)
    """Each world's hand torque/force limits (every hand DOF's ``joint_effort_limit``, MuJoCo's
    actuator force range) times one factor drawn uniformly from this range at build; (1, 1), the
    default: off."""

    # --- action scaling -------------------------------------------------------------------
    wrist_pos_scale: float = 0.02
    """Wrist position residual [m] per control step at |action| = 1."""
    wrist_rot_scale: float = 0.1
    """Wrist rotation residual [rad] (axis-angle norm per component) at |action| = 1."""
    wrist_frame: str = "root"
    """Frame of the wrist residuals: "root" (the wrist's own axes; the policy observes in this
    frame) or "world" (for scripted controllers in world coordinates). See `dexplore.sim.control`."""

    # --- divergence -----------------------------------------------------------------------
    max_abs_q: float = 10.0
    """A world whose |joint coordinate| exceeds this (m or rad, wrist hinges excepted) is flagged."""
    max_abs_qd: float = 200.0
    """A world whose |joint velocity| exceeds this (m/s or rad/s) is flagged."""

    # --- table ----------------------------------------------------------------------------
    table_half_extents: tuple[float, float, float] = (0.6, 0.6, 0.025)
    """Static table box half sizes [m]; its top is the plane z = 0."""
    contact_dist: float = 0.001
    """A hand body counts as touching the object when a MuJoCo contact between them has
    signed distance <= this [m]."""

    def validate(self) -> "SimConfig":
        def need(ok: bool, msg: str) -> None:
            if not ok:
                raise SimConfigError(f"SimConfig: {msg}")

        need(self.world_count >= 1, f"world_count must be >= 1, got {self.world_count}")
        need(self.device == "cpu" or self.device.startswith("cuda"), f"device {self.device!r} is not cpu/cuda:N")
        need(self.control_dt > 0.0, "control_dt must be > 0")
        need(self.substeps >= 1, "substeps must be >= 1")
        need(self.solver in ("newton", "cg"), f"solver {self.solver!r} is not newton/cg")
        need(self.integrator in ("implicitfast", "euler", "implicit"), f"integrator {self.integrator!r} unknown")
        need(self.cone in ("elliptic", "pyramidal"), f"cone {self.cone!r} is not elliptic/pyramidal")
        need(self.iterations >= 1 and self.ls_iterations >= 1, "iterations and ls_iterations must be >= 1")
        need(self.impratio >= 1.0, "impratio must be >= 1")
        need(self.tolerance >= 0.0 and self.ls_tolerance >= 0.0, "tolerance and ls_tolerance must be >= 0")
        need(self.njmax >= 1 and self.nconmax >= 1, "njmax and nconmax must be >= 1")
        need(self.capacity_margin >= 0.0, "capacity_margin must be >= 0")
        if self.capacity_file:
            from .peak_counts import read_peaks  # reads a small JSON; warp only on use

            try:
                read_peaks(self.capacity_file)
            except ValueError as e:
                raise SimConfigError(f"SimConfig: capacity_file {e}") from None
        need(0.0 <= self.contact_gap < 0.05, "contact_gap must be in [0, 0.05) m")
        need(self.friction > 0.0, "friction must be > 0")
        need(0.0 < self.restitution < 1.0, "restitution must be in (0, 1)")
        need(0.0 < self.min_damping_ratio <= 1.0, "min_damping_ratio must be in (0, 1]")
        need(not self.restitution_to_damping or self.contact_timeconst >= 2.0 * self.control_dt / self.substeps,
             "contact_timeconst must be >= 2 physics dt (MuJoCo rule)")
        need(self.collision_filter in COLLISION_FILTERS,
             f"collision_filter {self.collision_filter!r} is not one of {', '.join(COLLISION_FILTERS)}")
        need(self.reset_collision in RESET_COLLISIONS,
             f"reset_collision {self.reset_collision!r} is not one of {', '.join(RESET_COLLISIONS)}")
        need(self.hull_rule in HULL_RULES, f"hull_rule {self.hull_rule!r} is not one of {', '.join(HULL_RULES)}")
        need(0.0 < self.hull_convex_solidity <= 1.0, "hull_convex_solidity must be in (0, 1]")
        need(self.hull_tolerance >= 0.0 and self.hull_max >= 1, "hull_tolerance must be >= 0 and hull_max >= 1")
        need(self.density > 0.0, "density must be > 0")
        need(self.wrist_armature >= 0.0, "wrist_armature must be >= 0")
        for name in ("pd_gain_scale", "effort_limit_scale"):
            lo, hi = getattr(self, name)
            need(0.0 < lo <= hi, f"{name} must be a range 0 < lo <= hi, got {getattr(self, name)}")
        for name in ("friction_scale", "restitution_scale", "density_scale", "shape_scale"):
            lo, hi = getattr(self, name)
            need(0.0 < lo <= hi, f"{name} must satisfy 0 < lo <= hi, got {(lo, hi)}")
        need(self.shape_scale_bins >= 1, "shape_scale_bins must be >= 1")
        need(self.wrist_pos_scale > 0.0 and self.wrist_rot_scale > 0.0, "wrist scales must be > 0")
        need(self.wrist_frame in ("root", "world"), f"wrist_frame {self.wrist_frame!r} is not root/world")
        need(self.max_abs_q > 0.0 and self.max_abs_qd > 0.0, "divergence bounds must be > 0")
        need(all(h > 0.0 for h in self.table_half_extents), "table_half_extents must be > 0")
        return self

    @property
    def physics_dt(self) -> float:
        """Seconds per MuJoCo step."""
        return self.control_dt / self.substeps


SET_BY_CALLER = ("world_count", "device", "seed")
"""The fields whoever builds the world sets itself (the env from its task config, the benchmarks
from their flags), so neither a `--sim` override nor a preset's [sim] table may name them."""


def parse_overrides(items, fixed=SET_BY_CALLER) -> dict:
    """``KEY=VALUE`` strings (a CLI's ``--sim iterations=10 cone=pyramidal``) -> a dict of
    `SimConfig` field values, each coerced to its field's type (booleans as true/false/1/0).
    Fields in ``fixed`` (those the caller sets itself) and non-scalar fields are refused.
    Raises `SimConfigError` naming the item; the values themselves are checked by
    `SimConfig.validate` once applied."""
    defaults = SimConfig(world_count=1)
    allowed = sorted(f.name for f in fields(SimConfig)
                     if f.name not in fixed and isinstance(getattr(defaults, f.name), (bool, int, float, str)))
    out = {}
    for item in items:
        key, sep, value = str(item).partition("=")
        if not sep or key not in allowed:
            raise SimConfigError(f"--sim {item!r}: expected KEY=VALUE with KEY one of the SimConfig fields "
                                 f"{', '.join(allowed)}")
        default = getattr(defaults, key)
        try:
            if isinstance(default, bool):
                if value.lower() not in ("true", "false", "1", "0"):
                    raise ValueError("expected true or false")
                out[key] = value.lower() in ("true", "1")
            else:
                out[key] = type(default)(value)
        except ValueError as e:
            raise SimConfigError(f"--sim {item!r}: {key} takes {type(default).__name__} values ({e})") from None
    return out
