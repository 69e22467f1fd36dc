"""Build the Newton model: N worlds, each one hand on its 6-DoF wrist, one object (convex
hulls, per-world scale) and a static table whose top is z = 0.

Worlds are grouped by (object, shape-scale bin). One env builder is made per group and each
maximal run of consecutive worlds of the same group is merged with one batched
`ModelBuilder.replicate` call (much faster than `add_world` per world); build is fastest when
worlds of one object are contiguous in `object_index`. All worlds share one joint layout
(hand coordinates first, then the object's free joint), which `HandLayout` records.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import warp as wp

import newton
from newton import JointTargetMode

from dexplore.assets.hull_rule import HullRule, rule_hulls

from .collision_filter import filtered_hand_shapes
from .config import SimConfig
from .randomize import Randomization, restitution_solref, restitution_to_damping_ratio, solref_to_ke_kd


class SimBuildError(ValueError):
    """The hand spec, objects or object index cannot be built into a world."""


_log = logging.getLogger(__name__)  # progress lines (dexplore.sim.progress)

OBJECT_LABEL = "object"
TABLE_LABEL = "table"


@dataclass
class HandLayout:
    """Per-world index tables (indices local to one world) and joint data of the hand."""

    coords_per_world: int
    dofs_per_world: int
    bodies_per_world: int
    wrist_q: int
    """First wrist coordinate (x, y, z slides then rx, ry, rz hinges follow)."""
    wrist_X_p: np.ndarray
    """(7,) parent frame of the wrist joint in the world (pos, quat xyzw): the root body's rest
    pose in the model. Slides move along its axes; the palm's world rotation is
    wrist_X_p.q * Rx(rx) Ry(ry) Rz(rz), singular at ry = +-pi/2. The built-in hands rest palm
    down with the fingers along world +x, so the singularity is fingers vertical."""
    finger_names: list[str]
    finger_q: np.ndarray
    """(J,) int: coordinate (= DOF) index of each finger joint, model order."""
    finger_lower: np.ndarray
    finger_upper: np.ndarray
    """(J,) float: joint ranges [rad] of the finger joints."""
    actuated_finger: np.ndarray
    """(A,) int: finger slot (into finger_q) of each action channel, the spec's order."""
    mimic_driver: np.ndarray
    """(J,) int: action channel driving finger slot j (j's own channel if actuated)."""
    mimic_mult: np.ndarray
    mimic_offset: np.ndarray
    """(J,) float: target_j = mult * target(driver) + offset (1, 0 for actuated joints)."""
    root_body: int
    object_body: int
    object_q: int
    """First coordinate of the object's free joint (pos xyz, quat xyzw)."""
    object_dof: int
    contact_bodies: np.ndarray
    contact_body_names: list[str]
    keypoint_bodies: np.ndarray
    keypoint_offsets: np.ndarray
    """(K, 3) float32 offsets [m] in the body frame."""
    keypoint_names: list[str]
    extra: dict = field(default_factory=dict)


def _find(labels: Sequence[str], name: str, what: str, source: str) -> int:
    hits = [i for i, lab in enumerate(labels) if lab == name or lab.endswith("/" + name)]
    if len(hits) != 1:
        raise SimBuildError(f"{source}: {what} {name!r} matched {len(hits)} entries (need exactly 1)")
    return hits[0]


def build_hand_builder(hand, cfg: SimConfig) -> newton.ModelBuilder:
    """A builder holding one hand with PD gains on every DOF (wrist and fingers)."""
    hb = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(hb)
    hb.rigid_gap = cfg.contact_gap
    path = str(hand.model_path)
    kw = {}
    if hand.wrist_joints is None:
        # The wrist the env needs, added to a model without one (a stock hand's fixed or free
        # root): 3 prismatic + 3 revolute about x, y, z in this order, as in our MJCFs.
        base = newton.ModelBuilder.JointDofConfig
        kw["base_joint"] = {
            "joint_type": newton.JointType.D6,
            "linear_axes": [base(axis=(1, 0, 0)), base(axis=(0, 1, 0)), base(axis=(0, 0, 1))],
            "angular_axes": [base(axis=(1, 0, 0)), base(axis=(0, 1, 0)), base(axis=(0, 0, 1))],
        }
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if hand.model_format == "mjcf":
            hb.add_mjcf(path, enable_self_collisions=True, **kw)
        elif hand.model_format == "urdf":
            hb.add_urdf(path, enable_self_collisions=True, **kw)
        elif hand.model_format == "usd":
            try:
                hb.add_usd(path, enable_self_collisions=True, **kw)
            except ImportError as exc:  # Newton's USD importer needs the newton-usd-schemas plugin
                raise SimBuildError(f"{path}: building a USD hand needs newton-usd-schemas "
                                    f"(pip install newton-usd-schemas==0.6.0): {exc}") from None
        else:
            raise SimBuildError(f"{path}: unknown model_format {hand.model_format!r}")
    for w in caught:
        # a collider Newton cannot find would be dropped silently: the hand would train without it
        if "does not exist" in str(w.message):
            raise SimBuildError(f"{path}: {w.message}")
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if hand.wrist_joints is None:
        if hb.joint_count == 0 or hb.joint_parent[0] != -1:
            # Newton's USD importer adds a root joint (here: the wrist) only to an articulation
            raise SimBuildError(f"{path}: the hand's root body has no joint to the world, so the wrist cannot be added"
                                + ("; apply UsdPhysics.ArticulationRootAPI to the hand's root prim"
                                   if hand.model_format == "usd" else ""))
        _place_added_wrist(hb, hand, path)
    _no_self_collisions(hb)
    # Mimic joints follow their drivers through the PD targets (HandSpec), as in our MJCFs; the
    # importer's mimic equality constraints (URDF <mimic>) would fight the finger PD.
    for j in range(hb.joint_count):
        if hb.joint_mimic_joint[j] >= 0:
            hb.set_joint_mimic(j, None)

    kp_lin, kd_lin, kp_ang, kd_ang = (float(v) for v in hand.wrist_gains)
    kp_f, kd_f = (float(v) for v in hand.finger_gains)
    wrist_joint = 0
    if hb.joint_type[wrist_joint] != newton.JointType.D6 or sum(hb.joint_dof_dim[wrist_joint]) != 6:
        raise SimBuildError(f"{path}: the root joint must be a 6-DoF wrist (3 slides + 3 hinges in one body)")
    for axis_i, axis in enumerate(hb.joint_axis[:6]):
        if not np.allclose(np.asarray(axis), np.eye(3)[axis_i % 3]):
            raise SimBuildError(f"{path}: wrist DOF {axis_i} axis {tuple(axis)} is not x, y, z, x, y, z")
    for d in range(len(hb.joint_target_ke)):
        lin, ang = d < 3, 3 <= d < 6
        hb.joint_target_ke[d] = kp_lin if lin else kp_ang if ang else kp_f
        hb.joint_target_kd[d] = kd_lin if lin else kd_ang if ang else kd_f
        hb.joint_target_mode[d] = int(JointTargetMode.POSITION)
        if ang:
            hb.joint_armature[d] = max(float(hb.joint_armature[d]), cfg.wrist_armature)
        if d >= 6 and hand.finger_effort_limit is not None:
            # MuJoCo clamps the joint's total actuator force (P + D) to this (actfrcrange)
            hb.joint_effort_limit[d] = float(hand.finger_effort_limit)
    return hb


HAND_COLLISION_GROUP = -1
"""Newton collision group of every hand shape: a negative group collides with every other group
(object, table) and never within itself, so the hand has no self-contacts."""


def _no_self_collisions(hb: newton.ModelBuilder) -> None:
    """Turn the hand's self-contacts off with one collision group instead of a filter pair per
    shape pair. With pairs, MuJoCo's collision-mask compiler must encode every excluded pair in
    32 contype/conaffinity bits and gives up on a many-shape hand once the worlds hold different
    objects; one group is two bits, for any shape count."""
    for i in range(hb.shape_count):
        if hb.shape_flags[i] & int(newton.ShapeFlags.COLLIDE_SHAPES):
            hb.shape_collision_group[i] = HAND_COLLISION_GROUP
    hb.shape_collision_filter_pairs = []  # all hand-internal, covered by the group


def _place_added_wrist(hb: newton.ModelBuilder, hand, path: str) -> None:
    """Put the added wrist's parent frame at the root body's rest pose: its position as the
    model places the root, its rotation ``hand.wrist_rest_quat`` (default: the model's), so the
    slides and hinges turn about the rest frame's axes (``HandLayout.wrist_X_p``)."""
    X_p, X_c = hb.joint_X_p[0], hb.joint_X_c[0]
    if not np.allclose(np.asarray(X_c.p), 0.0, atol=1e-9):
        raise SimBuildError(f"{path}: the imported root has an offset child frame; cannot add the wrist")
    rest = wp.mul(X_p.q, wp.quat_inverse(X_c.q))  # the root body's orientation at zero coordinates
    if hand.wrist_rest_quat is not None:
        rest = wp.normalize(wp.quat(*(float(v) for v in hand.wrist_rest_quat)))
    hb.joint_X_p[0] = wp.transform(X_p.p, rest)
    hb.joint_X_c[0] = wp.transform_identity()


def hand_layout(hand, hb: newton.ModelBuilder, n_hand_bodies: int) -> HandLayout:
    """Index tables of the hand inside one world (object body/coords filled by the caller)."""
    src = str(hand.model_path)
    for j in range(1, hb.joint_count):
        if sum(hb.joint_dof_dim[j]) != 1 and hb.joint_type[j] != newton.JointType.FIXED:
            raise SimBuildError(f"{src}: finger joint {hb.joint_label[j]!r} is not a 1-DoF joint")
    finger_joints = [j for j in range(1, hb.joint_count) if sum(hb.joint_dof_dim[j]) == 1]
    finger_names = [hb.joint_label[j].rsplit("/", 1)[-1] for j in finger_joints]
    finger_q = np.array([hb.joint_q_start[j] for j in finger_joints], dtype=np.int32)
    if any(hb.joint_q_start[j] != hb.joint_qd_start[j] for j in finger_joints):
        raise SimBuildError(f"{src}: hand coordinates and DOFs are not aligned")
    lower = np.array([hb.joint_limit_lower[hb.joint_qd_start[j]] for j in finger_joints], np.float32)
    upper = np.array([hb.joint_limit_upper[hb.joint_qd_start[j]] for j in finger_joints], np.float32)

    slot = {n: i for i, n in enumerate(finger_names)}
    for name in list(hand.actuated_joints) + [m.joint for m in hand.mimic_joints]:
        if name not in slot:
            raise SimBuildError(f"{src}: joint {name!r} of the hand spec is not a finger joint of the model")
    actuated = np.array([slot[n] for n in hand.actuated_joints], dtype=np.int32)
    channel = {n: a for a, n in enumerate(hand.actuated_joints)}
    driver = np.full(len(finger_names), -1, dtype=np.int32)
    mult = np.ones(len(finger_names), np.float32)
    off = np.zeros(len(finger_names), np.float32)
    for a, s in enumerate(actuated):
        driver[s] = a
    for m in hand.mimic_joints:
        if m.driver not in channel:
            raise SimBuildError(f"{src}: mimic joint {m.joint!r} is driven by {m.driver!r}, which is not actuated")
        s = slot[m.joint]
        driver[s], mult[s], off[s] = channel[m.driver], float(m.multiplier), float(m.offset)
    if np.any(driver < 0):
        free = [finger_names[i] for i in np.flatnonzero(driver < 0)]
        raise SimBuildError(f"{src}: finger joints {free} are neither actuated nor mimic")

    labels = hb.body_label[:n_hand_bodies]
    root = _find(labels, hand.root_body, "root body", src)
    cbodies = np.array([_find(labels, b, "contact body", src) for b in hand.contact_bodies], np.int32)
    keypoints = hand.tracked_keypoints  # the wrist at the palm-aligned MANO wrist
    kbodies = np.array([_find(labels, k.body, f"keypoint {k.name!r} body", src) for k in keypoints], np.int32)
    koff = np.array([k.offset for k in keypoints], np.float32).reshape(-1, 3)
    X_p = hb.joint_X_p[0]
    return HandLayout(
        coords_per_world=0, dofs_per_world=0, bodies_per_world=0, wrist_q=hb.joint_q_start[0],
        wrist_X_p=np.array([*X_p.p, *X_p.q], np.float32), finger_names=finger_names, finger_q=finger_q,
        finger_lower=lower, finger_upper=upper, actuated_finger=actuated, mimic_driver=driver,
        mimic_mult=mult, mimic_offset=off, root_body=root, object_body=-1, object_q=-1, object_dof=-1,
        contact_bodies=cbodies, contact_body_names=list(hand.contact_bodies), keypoint_bodies=kbodies,
        keypoint_offsets=koff, keypoint_names=[k.name for k in keypoints],
    )


def hand_only_layout(hand, cfg: SimConfig) -> HandLayout:
    """The hand's index tables and joint data (finger ranges, mimic map, wrist parent frame)
    from its model file alone, without building worlds: what an exported policy needs to turn
    actions into joint targets."""
    hb = build_hand_builder(hand, cfg)
    return hand_layout(hand, hb, hb.body_count)


def _hull_meshes(obj, cfg: SimConfig) -> list[newton.Mesh]:
    """The object's collision hulls as Newton meshes: its own, or those `cfg.hull_rule` "shape" picks."""
    hulls = obj.hulls
    if cfg.hull_rule == "shape":
        rule = HullRule(cfg.hull_convex_solidity, cfg.hull_tolerance, cfg.hull_max)
        hulls = rule_hulls(obj.mesh, obj.hulls, rule, name=obj.name)
    return [newton.Mesh(np.asarray(v, np.float32), np.asarray(f, np.int32).flatten()) for v, f in hulls]


def _env_builder(hb, meshes, obj, scale: float, cfg: SimConfig, hand_init_pos,
                 table_filtered: Sequence[int] = ()) -> newton.ModelBuilder:
    """One world: the hand, the object on its hulls at ``scale``, the table; the hand shapes
    ``table_filtered`` (indices into ``hb``) get no contact with the table."""
    eb = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(eb)
    eb.rigid_gap = cfg.contact_gap
    eb.add_builder(hb)
    # wrist slides start the palm at the world point hand_init_pos (above the table); they
    # move along the axes of the joint's parent frame, which the MJCF may rotate
    local = wp.transform_point(wp.transform_inverse(hb.joint_X_p[0]), wp.vec3(*(float(v) for v in hand_init_pos)))
    for i in range(3):
        eb.joint_q[i] = float(local[i])
        eb.joint_target_q[i] = float(local[i])
    z0 = float(obj.rest_height) * scale + 0.002
    body = eb.add_body(xform=wp.transform((0.0, 0.0, z0), wp.quat_identity()), label=OBJECT_LABEL)
    # Placeholder material: friction/solref are written per world after finalize (randomization).
    sc = newton.ModelBuilder.ShapeConfig(density=cfg.density, mu=cfg.friction)
    for k, m in enumerate(meshes):
        eb.add_shape_convex_hull(body, mesh=m, scale=(scale, scale, scale), cfg=sc, label=f"{OBJECT_LABEL}_hull{k}",
                                 custom_attributes={"mujoco:geom_priority": 1})
    hx, hy, hz = cfg.table_half_extents
    table = eb.add_shape_box(-1, xform=wp.transform((0.0, 0.0, -hz), wp.quat_identity()), hx=hx, hy=hy, hz=hz,
                             label=TABLE_LABEL)
    for s in table_filtered:  # add_builder put the hand's shapes first, in hb's order
        eb.add_shape_collision_filter_pair(int(s), table)
    return eb


def build_model(hand, objects, object_index: np.ndarray, rnd: Randomization, cfg: SimConfig,
                hand_init_pos=(0.0, 0.0, 0.3)) -> tuple[newton.Model, HandLayout, dict]:
    """Finalize the N-world model on `cfg.device`; returns (model, layout, timings [s])."""
    import time

    t0 = time.perf_counter()
    n = cfg.world_count
    object_index = np.asarray(object_index)
    if object_index.shape != (n,) or not np.issubdtype(object_index.dtype, np.integer):
        raise SimBuildError(f"object_index must be an int array of shape ({n},), got {object_index.shape} {object_index.dtype}")
    if len(objects) == 0 or object_index.min() < 0 or object_index.max() >= len(objects):
        raise SimBuildError(f"object_index values must lie in [0, {len(objects)})")
    _log.info(f"building {n} worlds: {hand.name} hand model...")
    hb = build_hand_builder(hand, cfg)
    n_hand_bodies = hb.body_count
    layout = hand_layout(hand, hb, n_hand_bodies)
    table_filtered = filtered_hand_shapes(hb, layout.root_body, cfg.collision_filter)
    meshes = {}
    envs = {}
    group = object_index.astype(np.int64) * cfg.shape_scale_bins + rnd.shape_bin
    variants = len(np.unique(group))
    _log.info(f"building {n} worlds: {variants} object/scale variants of {len(np.unique(object_index))} objects "
              f"({time.perf_counter() - t0:.1f} s so far)...")
    scene = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(scene)
    scene.rigid_gap = cfg.contact_gap
    start = 0
    while start < n:
        g = group[start]
        stop = start + 1
        while stop < n and group[stop] == g:
            stop += 1
        if g not in envs:
            o = int(object_index[start])
            if o not in meshes:
                meshes[o] = _hull_meshes(objects[o], cfg)
            envs[g] = _env_builder(hb, meshes[o], objects[o], float(rnd.shape_scale[start]), cfg, hand_init_pos,
                                   table_filtered)
        scene.replicate(envs[g], stop - start)
        start = stop
    t1 = time.perf_counter()
    _log.info(f"building {n} worlds: finalizing the model on {cfg.device} ({t1 - t0:.1f} s so far)...")
    model = scene.finalize(device=cfg.device)
    t2 = time.perf_counter()

    # All worlds must share one layout; the kernels index joint_q as [world * nq + local].
    nq, nqd, nb = model.joint_coord_count // n, model.joint_dof_count // n, model.body_count // n
    if nq * n != model.joint_coord_count or nb * n != model.body_count:
        raise SimBuildError("worlds do not share one joint layout")
    qs = model.joint_q_start.numpy()
    jw = model.joint_world.numpy()
    per_world_j = model.joint_count // n
    if not np.array_equal(jw, np.repeat(np.arange(n), per_world_j)) or not np.array_equal(
        qs[:-1:per_world_j] if len(qs) == model.joint_count + 1 else qs[::per_world_j], np.arange(n) * nq
    ):
        raise SimBuildError("worlds are not world-major with equal joint counts")
    layout.coords_per_world, layout.dofs_per_world, layout.bodies_per_world = nq, nqd, nb
    layout.object_body = n_hand_bodies
    layout.object_q = int(qs[per_world_j - 1])
    layout.object_dof = int(model.joint_qd_start.numpy()[per_world_j - 1])
    if layout.object_q != nq - 7:
        raise SimBuildError("the object's free joint is not the last joint of a world")
    return model, layout, {"merge_s": t1 - t0, "finalize_s": t2 - t1}


def apply_material(model: newton.Model, layout: HandLayout, rnd: Randomization, cfg: SimConfig,
                   base_mass: np.ndarray, base_inertia: np.ndarray) -> None:
    """Write the per-world object friction, contact solref (restitution) and mass/inertia
    (density) into the model arrays; call `solver.notify_model_changed` afterwards."""
    n = cfg.world_count
    shape_body = model.shape_body.numpy()
    obj_bodies = np.arange(n) * layout.bodies_per_world + layout.object_body
    is_obj = np.isin(shape_body, obj_bodies)
    world_of_shape = np.where(is_obj, (shape_body - layout.object_body) // max(layout.bodies_per_world, 1), -1)
    obj_shapes = np.flatnonzero(is_obj)
    w = world_of_shape[obj_shapes]
    mu = model.shape_material_mu.numpy().copy()
    mu[obj_shapes] = cfg.friction * rnd.friction_scale[w]
    model.shape_material_mu.assign(mu)
    if cfg.restitution_to_damping:
        e = np.clip(cfg.restitution * rnd.restitution_scale[w], 0.0, 0.999)
        zeta = restitution_to_damping_ratio(e, cfg.min_damping_ratio)
        ke_o, kd_o = solref_to_ke_kd(*restitution_solref(cfg.contact_timeconst, zeta))
        ke = model.shape_material_ke.numpy().copy()
        kd = model.shape_material_kd.numpy().copy()
        ke[obj_shapes], kd[obj_shapes] = ke_o, kd_o
        model.shape_material_ke.assign(ke)
        model.shape_material_kd.assign(kd)
    rest = model.shape_material_restitution.numpy().copy()
    rest[obj_shapes] = np.clip(cfg.restitution * rnd.restitution_scale[w], 0.0, 1.0)
    model.shape_material_restitution.assign(rest)  # kept for other solvers / inspection

    mass = model.body_mass.numpy().copy()
    inertia = model.body_inertia.numpy().copy()
    mass[obj_bodies] = base_mass * rnd.density_scale
    inertia[obj_bodies] = base_inertia * rnd.density_scale[:, None, None]
    model.body_mass.assign(mass)
    model.body_inertia.assign(inertia)
    inv_m = model.body_inv_mass.numpy().copy()
    inv_i = model.body_inv_inertia.numpy().copy()
    inv_m[obj_bodies] = 1.0 / mass[obj_bodies]
    inv_i[obj_bodies] = np.linalg.inv(inertia[obj_bodies])
    model.body_inv_mass.assign(inv_m)
    model.body_inv_inertia.assign(inv_i)
