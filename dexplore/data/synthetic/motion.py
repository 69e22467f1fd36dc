"""Sequence synthesis: approach, grasp, lift, move/rotate, place, release, retreat.

While grasped the object follows the hand rigidly: object pose = wrist pose composed with
the inverse of the grasp's wrist-in-object pose. The object starts and ends at rest on the
table (origin at z = rest_height, upright, any yaw)."""

from __future__ import annotations

import numpy as np

from dexplore.data.reference import Reference
from dexplore.data.rotations import axis_angle_to_quat, quat_mul, quat_rotate, quat_slerp
from dexplore.data.synthetic.grasp import Grasp
from dexplore.data.synthetic.hand_model import RIGHT_HAND, HandModel, hand_fk

__all__ = ["PHASES", "min_jerk", "synthesize_sequence"]

PHASES = ("approach", "close", "lift", "move", "place", "release", "retreat")
"""Phases in order."""

_DURATION = {
    "approach": (0.8, 1.1),
    "close": (0.35, 0.5),
    "lift": (0.5, 0.8),
    "move": (0.8, 1.3),
    "place": (0.5, 0.8),
    "release": (0.3, 0.45),
    "retreat": (0.5, 0.7),
}
"""Duration range of each phase [s]; totals 3.75-5.65 s."""


def min_jerk(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk time scaling 10u^3 - 15u^4 + 6u^5 of u in [0, 1]."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u * u)


def _yaw(psi: float) -> np.ndarray:
    return axis_angle_to_quat(np.array([0.0, 0.0, psi]))


def synthesize_sequence(
    name: str,
    object_id: str,
    rest_height: float,
    grasp: Grasp,
    rng: np.random.Generator,
    *,
    fps: float = 30.0,
    model: HandModel = RIGHT_HAND,
    max_tilt: float = 0.35,
) -> Reference:
    """One clean right-hand sequence around ``grasp`` (object frame), at ``fps``.

    Random draws: start position and yaw of the object, phase durations, approach distance
    (15-25 cm), lift height (8-16 cm), horizontal move (5-20 cm), yaw change (up to 45 deg)
    and a tilt bump during the move (up to ``max_tilt`` rad, dropped if it would take a hand
    keypoint below the table)."""
    dur = {p: rng.uniform(*_DURATION[p]) for p in PHASES}
    p0 = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rest_height])
    psi0 = rng.uniform(-np.pi, np.pi)
    approach_dist = rng.uniform(0.15, 0.25)
    retreat_dist = rng.uniform(0.12, 0.2)
    lift = rng.uniform(0.08, 0.16)
    heading = rng.uniform(-np.pi, np.pi)
    move = rng.uniform(0.05, 0.2) * np.array([np.cos(heading), np.sin(heading), 0.0])
    dpsi = rng.uniform(-0.8, 0.8)
    tilt = rng.uniform(0.0, max_tilt)
    tilt_axis = np.array([-np.sin(heading), np.cos(heading), 0.0])
    wobble = rng.normal(size=3) * 0.08  # approach orientation offset [rad]
    for attempt in range(2):
        ref = _build(name, object_id, grasp, fps, model, dur, p0, psi0, approach_dist, retreat_dist, lift, move, dpsi, tilt, tilt_axis, wobble)
        if ref.keypoints[..., 2].min() > 0.0 or attempt == 1:
            return ref
        tilt = 0.0
    return ref


def _build(name, object_id, grasp, fps, model, dur, p0, psi0, approach_dist, retreat_dist, lift, move, dpsi, tilt, tilt_axis, wobble):
    edges = np.cumsum([0.0] + [dur[p] for p in PHASES])
    n = int(round(edges[-1] * fps)) + 1
    t = np.arange(n) / fps
    phase = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, len(PHASES) - 1)
    u = np.clip((t - edges[phase]) / np.array([dur[p] for p in PHASES])[phase], 0.0, 1.0)
    s = min_jerk(u)
    ph = {p: phase == i for i, p in enumerate(PHASES)}

    q0 = _yaw(psi0)
    p1 = p0 + move
    q1 = _yaw(psi0 + dpsi)
    obj_p = np.zeros((n, 3))
    obj_q = np.zeros((n, 4))
    obj_p[:] = p0
    obj_q[:] = q0
    up = np.array([0.0, 0.0, lift])
    m = ph["lift"]
    obj_p[m] = p0 + s[m, None] * up
    m = ph["move"]
    obj_p[m] = p0 + up + s[m, None] * move
    bump = axis_angle_to_quat(tilt * np.sin(np.pi * s[m])[:, None] * tilt_axis)
    obj_q[m] = quat_mul(bump, quat_slerp(np.broadcast_to(q0, (m.sum(), 4)), np.broadcast_to(q1, (m.sum(), 4)), s[m]))
    m = ph["place"]
    obj_p[m] = p1 + (1.0 - s[m, None]) * up
    obj_q[m] = q1
    for p in ("release", "retreat"):
        obj_p[ph[p]] = p1
        obj_q[ph[p]] = q1

    # wrist = object pose composed with the grasp's wrist-in-object pose
    wrist_q = quat_mul(obj_q, grasp.wrist_quat[None])
    wrist_p = obj_p + quat_rotate(obj_q, grasp.wrist_pos[None])
    a0 = quat_rotate(q0, grasp.approach)
    a1 = quat_rotate(q1, grasp.approach)
    z = np.array([0.0, 0.0, 1.0])
    g0p, g0q = wrist_p[ph["close"]][0], wrist_q[ph["close"]][0]
    pre_p = g0p - approach_dist * a0 + 0.04 * z
    pre_q = quat_mul(axis_angle_to_quat(wobble), g0q)
    m = ph["approach"]
    wrist_p[m] = pre_p + s[m, None] * (g0p - pre_p)
    wrist_q[m] = quat_slerp(np.broadcast_to(pre_q, (m.sum(), 4)), np.broadcast_to(g0q, (m.sum(), 4)), s[m])
    m = ph["retreat"]
    r0 = wrist_p[ph["release"]][-1]
    wrist_p[m] = r0 + s[m, None] * (-retreat_dist * a1 + 0.05 * z)
    wrist_q[m] = wrist_q[ph["release"]][-1]

    relaxed = grasp.open_params.copy()
    relaxed[:, 1:] = 0.3
    params = np.zeros((n, 5, 4))
    blends = {
        "approach": (relaxed, grasp.open_params),
        "close": (grasp.open_params, grasp.params),
        "release": (grasp.params, grasp.open_params),
        "retreat": (grasp.open_params, relaxed),
    }
    for p in PHASES:
        m = ph[p]
        a, b = blends.get(p, (grasp.params, grasp.params))
        params[m] = a + s[m, None, None] * (b - a)
    rot = model.local_rotations(params)
    rot[:, 0] = wrist_q
    keypoints = hand_fk(model, wrist_p, rot)
    frames = {p: [int(np.flatnonzero(ph[p])[0]), int(np.flatnonzero(ph[p])[-1]) + 1] for p in PHASES if ph[p].any()}
    c = grasp.candidate
    meta = {
        "source": "synthetic",
        "phases": frames,
        "grasp": {
            "family": c.family,
            "yaw": c.yaw,
            "target": list(c.target),
            "opposition": c.opposition,
            "spread": c.spread,
            "tilt": c.tilt,
            "contact_fingers": [f for f, on in zip(("thumb", "index", "middle", "ring", "pinky"), grasp.contact) if on],
            "tip_distance_mm": [round(float(d) * 1000.0, 3) for d in grasp.tip_distance],
        },
        "grasp_quality": grasp.quality.as_meta(),
        "motion": {"lift": lift, "move": move.tolist(), "yaw_change": dpsi, "tilt": tilt, "approach_distance": approach_dist},
    }
    return Reference(
        name=name,
        keypoints=keypoints,
        joint_rotations=rot,
        object_pos=obj_p,
        object_quat=obj_q,
        object_id=object_id,
        fps=fps,
        side="right",
        meta=meta,
    )
