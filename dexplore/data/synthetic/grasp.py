"""Grasp synthesis for the synthetic corpus: palm placement + finger closing on a mesh.

Everything here works in the object frame with the object at rest on the table (the table
is the plane z = -rest_height). A candidate fixes the hand orientation, the point of the
object the palm faces and the thumb opposition; the palm then slides toward the object
until it is ``PALM_CLEARANCE`` from the surface, and each finger closes (all its joints
together, a joint freezing once the link it moves touches, GraspIt!-style) until its
fingertip keypoint reaches the surface. Hand keypoints are joint centres, so the joints and
links keep a finger half-thickness of clearance; the tip keypoint is a surface point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from dexplore.data.rotations import matrix_to_quat
from dexplore.data.synthetic.grasp_quality import MIN_OPPOSITION_DEG, GraspQuality, grasp_quality
from dexplore.data.synthetic.hand_model import FINGER_KEYPOINTS, FINGERS, RIGHT_HAND, HandModel, hand_fk

__all__ = [
    "GraspCandidate",
    "Grasp",
    "PALM_CLEARANCE",
    "FINGER_RADIUS",
    "RIM_WIDTH",
    "close_hand",
    "synthesize_grasps",
    "select_grasps",
    "grasp_candidates",
]

PALM_CLEARANCE = 0.012
"""Palm joint line to object surface [m] (half the palm thickness)."""
FINGER_RADIUS = 0.008
"""Finger joint line to surface [m] (half the finger thickness), tapering to 0 at the tip."""
PARAM_MAX = np.array([[1.6, 1.2, 0.9, 1.3], [0.0, 1.6, 1.8, 1.3], [0.0, 1.6, 1.8, 1.3], [0.0, 1.6, 1.8, 1.3], [0.0, 1.6, 1.8, 1.3]])
"""Limits of the closing parameters per finger (FINGERS order): the thumb closes its
opposition too, the fingers keep their spread (entry 0 unused for them) [rad]."""
PARAM_RATE = np.array([[1.0, 0.8, 1.0, 1.0], [0.0, 1.0, 1.0, 0.75], [0.0, 1.0, 1.0, 0.75], [0.0, 1.0, 1.0, 0.75], [0.0, 1.0, 1.0, 0.75]])
"""Relative parameter speeds while closing (distal joints lag, as in a human grasp)."""
THUMB_OPEN_OPPOSITION = 0.3
"""Thumb opposition of the open hand during the approach [rad] (the thumb opens wide)."""
_SCAN = 32
_REFINE = 16
_LINK_SAMPLES = 3
_EVENT_CHUNK = 8
"""Rows of a finger trajectory whose clearances are queried together (speed only: any
chunk gives the same grasps)."""
_APPROACH_CHUNK = 10
"""Steps of the palm's approach whose clearances are queried together (speed only)."""


@dataclass(frozen=True)
class GraspCandidate:
    """Where and how the hand approaches (object frame)."""

    family: str
    """``"side"`` (palm faces the object horizontally, thumb up) or ``"top"`` (palm down)."""
    yaw: float
    """Heading of the approach (side) or of the fingers (top) about z [rad]."""
    target: tuple[float, float, float]
    """Object-frame point the palm centre faces [m]."""
    palm_point: float
    """Where along wrist -> middle knuckle the palm faces the target (0 wrist, 1 knuckle)."""
    opposition: float
    """Thumb opposition [rad]."""
    spread: float
    """Finger spread scale [rad] (index +, pinky -)."""
    tilt: float = 0.0
    """Rotation of the hand about the palm normal [rad]; for side grasps > 0 lifts the
    fingers, so the little finger clears the table."""


@dataclass(frozen=True, eq=False)
class Grasp:
    """A synthesized grasp: hand pose in the object frame + finger parameters."""

    candidate: GraspCandidate
    wrist_pos: np.ndarray
    """Wrist position in the object frame [m], (3,)."""
    wrist_quat: np.ndarray
    """Hand-to-object rotation, (4,) xyzw."""
    open_params: np.ndarray
    """Finger parameters before closing, (5, 4) [rad]."""
    params: np.ndarray
    """Closed finger parameters, (5, 4) [rad]."""
    tip_distance: np.ndarray
    """Unsigned fingertip-to-surface distance [m] (5,) (negative = inside)."""
    contact: np.ndarray
    """Which fingertips touch (5,) bool."""
    approach: np.ndarray
    """Unit direction the hand moves in to reach the grasp (object frame), (3,)."""
    score: float
    """Ranking of the grasp (higher is better; <= 0 unusable, see :func:`_score`)."""
    quality: GraspQuality
    """Opposition / lever figures of the closed grasp."""


class _Scene:
    """Signed clearance of points (object frame) to the object and the table; > 0 outside."""

    def __init__(self, mesh: trimesh.Trimesh, rest_height: float):
        self.mesh = mesh
        self.table_z = -rest_height
        self.radius = float(np.max(np.linalg.norm(mesh.vertices, axis=1)))

    def object_distance(self, pts: np.ndarray) -> np.ndarray:
        shape = pts.shape[:-1]
        flat = pts.reshape(-1, 3)
        out = np.full(len(flat), 1.0)
        near = np.linalg.norm(flat, axis=1) < self.radius + 0.03
        if near.any():
            out[near] = -trimesh.proximity.signed_distance(self.mesh, flat[near])
        return out.reshape(shape)

    def clearance(self, pts: np.ndarray) -> np.ndarray:
        return self.clearance_and_object_distance(pts)[0]

    def clearance_and_object_distance(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(clearance, object distance) of ``pts`` from one mesh query."""
        d = self.object_distance(pts)
        return np.minimum(d, pts[..., 2] - self.table_z), d


def _hand_rotation(c: GraspCandidate) -> np.ndarray:
    """Hand-frame axes in the object frame: x_h = -fingers, y_h = -palm normal, z_h = thumb side."""
    h = np.array([np.cos(c.yaw), np.sin(c.yaw), 0.0])
    z = np.array([0.0, 0.0, 1.0])
    if c.family == "side":
        n, f = h, np.cross(h, z)  # thumb side f x n = +z
    elif c.family == "top":
        n, f = -z, h
    else:
        raise ValueError(f"unknown grasp family {c.family!r}")
    t = np.cross(f, n)
    f = np.cos(c.tilt) * f + np.sin(c.tilt) * t
    return np.stack([-f, -n, np.cross(f, n)], axis=1)


def _finger_points(model: HandModel, kp: np.ndarray, finger: int):
    """Points along one finger's links (..., P, 3) and their required clearance (P,),
    and the link each belongs to (P,)."""
    ids = FINGER_KEYPOINTS[FINGERS[finger]]
    s = np.linspace(0.0, 1.0, _LINK_SAMPLES + 1)[1:]
    pts, clear, link = [], [], []
    for k in range(3):
        a, b = kp[..., ids[k], :], kp[..., ids[k + 1], :]
        pts.append(a[..., None, :] + s[:, None] * (b - a)[..., None, :])
        clear.append(np.full(len(s), FINGER_RADIUS) if k < 2 else FINGER_RADIUS * (1.0 - s))
        link.append(np.full(len(s), k))
    return np.concatenate(pts, axis=-2), np.concatenate(clear), np.concatenate(link)


def _fk_local(model, wrist_pos, wrist_quat, params):
    rot = model.local_rotations(params)
    rot[..., 0, :] = wrist_quat
    return hand_fk(model, wrist_pos, rot)


def close_finger(scene: _Scene, model: HandModel, wrist_pos, wrist_quat, params: np.ndarray, finger: int, limit: np.ndarray):
    """Close one finger of ``params`` (5, 4) in place up to ``limit`` (4,); returns
    (tip clearance [m], contact)."""
    rate = PARAM_RATE[finger] * np.maximum(limit - params[finger], 0.0) / _SCAN
    active = rate > 0
    q = params[finger].copy()
    relaxed = False
    for _ in range(5):
        if not active.any():
            break
        steps = np.arange(0, _SCAN + 1)[:, None] * (rate * active)
        traj = np.minimum(q + steps, np.maximum(limit, q))
        event = _first_event(scene, model, wrist_pos, wrist_quat, params, finger, traj, relaxed)
        if event is None:
            q = traj[-1]
            break
        k, kind, link = event
        if k > 0:
            # refine between the last clear row and the first touching one
            fine = traj[k - 1] + np.linspace(0.0, 1.0, _REFINE + 1)[:, None] * (traj[k] - traj[k - 1])
            k, kind, link = _first_event(scene, model, wrist_pos, wrist_quat, params, finger, fine, relaxed) or (_REFINE, kind, link)
            traj = fine
        if kind == "tip":
            q = traj[k]
            break
        q = traj[max(k - 1, 0)]
        # link k moves with parameters 0..k+1 (the base rotation holds two)
        active[: link + 2] = False
        if link == 2 and not relaxed:
            # the pad touches before the tip: roll the last joint until the tip reaches the
            # surface, the pad only kept out of the object
            relaxed = True
            active[3] = True
    params[finger] = q
    kp = _fk_local(model, wrist_pos, wrist_quat, params)
    tip = FINGER_KEYPOINTS[FINGERS[finger]][3]
    d = float(scene.object_distance(kp[tip][None])[0])
    return d, bool(d < 0.003)


def _first_event(scene, model, wrist_pos, wrist_quat, params, finger, flex_traj, relaxed=False):
    """First row of ``flex_traj`` (N, 4) at which the tip reaches the object ("tip") or a link
    point violates its clearance ("link"); None if none. Returns (row, kind, link)."""
    p = np.repeat(params[None], len(flex_traj), axis=0)
    p[:, finger] = flex_traj
    kp = _fk_local(model, wrist_pos, wrist_quat, p)
    pts, clear, link = _finger_points(model, kp, finger)
    if relaxed:
        clear = np.where(link == 2, 0.0, clear)
    # the mesh queries are the cost and the event comes early (a third of the way on
    # average): query rows a chunk at a time, so the rows after the event are never queried
    for start in range(0, len(flex_traj), _EVENT_CHUNK):
        clearance, d_obj = scene.clearance_and_object_distance(pts[start : start + _EVENT_CHUNK])
        margin = clearance - clear
        for i in range(len(margin)):
            if d_obj[i, -1] <= 0.0:  # the last point is the tip
                return start + i, "tip", 2
            bad = np.flatnonzero(margin[i, :-1] < 0.0)
            if bad.size:
                return start + i, "link", int(link[bad].max())
    return None


def _palm_points(kp: np.ndarray) -> np.ndarray:
    mcp = kp[..., [5, 9, 13, 17], :]
    wrist = kp[..., :1, :]
    return np.concatenate([wrist, mcp, 0.5 * (wrist + mcp), kp[..., 1:2, :]], axis=-2)


def close_hand(
    mesh: trimesh.Trimesh, rest_height: float, c: GraspCandidate, model: HandModel = RIGHT_HAND
) -> Grasp | None:
    """Place the palm for candidate ``c`` and close every finger; None when the open hand
    cannot reach the target without touching the object or the table."""
    scene = _Scene(mesh, rest_height)
    rot = _hand_rotation(c)
    quat = matrix_to_quat(rot)
    n = -rot[:, 1]
    open_params = np.zeros((5, 4))
    open_params[0, 0] = THUMB_OPEN_OPPOSITION
    open_params[1:, 0] = c.spread * np.array([1.0, 0.0, -0.7, -1.4])
    limits = PARAM_MAX.copy()
    limits[0, 0] = c.opposition
    limits[1:, 0] = open_params[1:, 0]
    rest_kp = _fk_local(model, np.zeros(3), quat, open_params)
    palm_ref = c.palm_point * rest_kp[9]  # on the wrist -> middle-knuckle line
    lam = np.linspace(scene.radius + 0.06, 0.0, 90)
    wrists = np.asarray(c.target)[None] - n[None] * lam[:, None] - palm_ref[None]
    kp = rest_kp[None] + wrists[:, None, :]
    fingers = np.concatenate([_finger_points(model, kp, f)[0] for f in range(5)], axis=-2)
    palm = _palm_points(kp)
    ok = np.ones(len(lam), bool)
    # query the approach a chunk of steps at a time, up to the first step that touches
    for start in range(0, len(lam), _APPROACH_CHUNK):
        rows = slice(start, start + _APPROACH_CHUNK)
        ok[rows] = np.concatenate(
            [scene.clearance(palm[rows]) > PALM_CLEARANCE, scene.clearance(fingers[rows]) > FINGER_RADIUS * 0.5],
            axis=1,
        ).all(axis=1)
        if not ok[rows].all():
            break
    if not ok[0]:
        return None  # the open hand already collides far away (e.g. with the table)
    stop = int(np.argmin(ok)) - 1 if not ok.all() else len(lam) - 1
    wrist = wrists[stop]
    params = open_params.copy()
    dist = np.zeros(5)
    contact = np.zeros(5, bool)
    for f in range(5):
        dist[f], contact[f] = close_finger(scene, model, wrist, quat, params, f, limits[f])
    tips = _fk_local(model, wrist, quat, params)[[4, 8, 12, 16, 20]]
    quality = grasp_quality(mesh, tips, contact)
    return Grasp(c, wrist, quat, open_params, params, dist, contact, n, _score(quality), quality)


LEVER_WEIGHT = 40.0
"""Score lost per metre of lever (see :func:`_score`) [1/m]."""


def _score(q: GraspQuality) -> float:
    """Force-closure-plausible grasps only: the thumb must oppose a finger by more than
    ``MIN_OPPOSITION_DEG`` (else -1). Then contacts count, opposition up to 180 deg adds up
    to 4, and the lever loses ``LEVER_WEIGHT`` per metre: the smaller of the centre-of-mass
    offset from the thumb-finger segment (a power grasp straddling the centre of mass) and
    the pinch width (a pinch across a thin part, e.g. a plate rim)."""
    if not q.opposes:
        return -1.0
    lever = min(q.com_offset, q.pinch_width)
    return float(q.contacts + 4.0 * (q.opposition_deg - MIN_OPPOSITION_DEG) / (180.0 - MIN_OPPOSITION_DEG) - LEVER_WEIGHT * lever)


RIM_WIDTH = 0.12
"""Objects whose narrow horizontal extent is wider than this [m] cannot be spanned by a
top grasp; their top candidates also pinch the rim (thumb on top, fingers curled over the
edge and under it)."""


def grasp_candidates(mesh: trimesh.Trimesh, rest_height: float, rng: np.random.Generator, count: int = 12) -> list[GraspCandidate]:
    """Random candidates suited to the object's shape: side grasps (thumb up) for objects
    tall enough that the little finger clears the table, top grasps along the long
    horizontal axis otherwise (and for everything, as alternatives), and for objects wider
    than ``RIM_WIDTH`` rim pinches: a top grasp near the edge with the fingers pointing
    outward, so they curl over the rim and under it while the thumb presses on top (what a
    person does with a plate lying on a table; the table rules out fingers under the
    middle)."""
    lo, hi = mesh.bounds
    height = hi[2] - lo[2]
    ext = hi[:2] - lo[:2]
    long_axis = 0 if ext[0] >= ext[1] else 1
    families = (["side"] * 2 if height >= 0.075 else []) + ["top"]
    if ext.min() > RIM_WIDTH:
        families += ["rim"] * 3
    out = []
    for _ in range(count):
        fam = families[rng.integers(len(families))]
        if fam == "side":
            z = max(lo[2] + 0.07, lo[2] + height * rng.uniform(0.4, 0.6))
            target = (0.0, 0.0, float(min(z, hi[2] - 0.015)))
            yaw = rng.uniform(-np.pi, np.pi)
            out.append(
                GraspCandidate(
                    "side", yaw, target, rng.uniform(0.8, 1.05), rng.uniform(0.9, 1.4), rng.uniform(0.0, 0.12), rng.uniform(0.15, 0.45)
                )
            )
        elif fam == "rim":
            phi = rng.uniform(-np.pi, np.pi)
            r = 0.5 * ext.min() - rng.uniform(0.04, 0.065)
            target = (float(r * np.cos(phi)), float(r * np.sin(phi)), float(0.5 * (lo[2] + hi[2])))
            # turned a little toward the thumb, the index comes under the rim where the thumb presses
            yaw = phi + rng.uniform(-0.1, 0.35)
            out.append(GraspCandidate("top", yaw, target, rng.uniform(0.75, 0.95), rng.uniform(1.3, 1.6), rng.uniform(0.0, 0.12)))
        else:
            along = np.zeros(3)
            along[long_axis] = rng.uniform(-0.7, 0.7) * 0.5 * ext[long_axis]
            base = np.pi / 2 if long_axis == 0 else 0.0
            if ext[long_axis] > 1.8 * ext[1 - long_axis] and rng.uniform() < 0.5:
                # fingers along a slender object, palm beside its axis: the thumb and the
                # little fingers pinch its sides (a knife or hammer handle held from above)
                base -= np.pi / 2
                along[1 - long_axis] = rng.uniform(-0.035, 0.0)
            target = (float(along[0]), float(along[1]), float(0.5 * (lo[2] + hi[2])))
            # fingers across the long axis: thumb and fingers pinch the narrow side
            yaw = base + rng.choice([0.0, np.pi]) + rng.uniform(-0.3, 0.3)
            out.append(GraspCandidate("top", yaw, target, rng.uniform(0.75, 1.0), rng.uniform(1.0, 1.5), rng.uniform(0.0, 0.15)))
    return out


def _distinct(a: Grasp, b: Grasp) -> bool:
    """Grasps differ in where the hand holds the object, its heading or the touching fingers."""
    dyaw = abs((a.candidate.yaw - b.candidate.yaw + np.pi) % (2 * np.pi) - np.pi)
    far = np.linalg.norm(a.wrist_pos - b.wrist_pos) > 0.01
    return bool(far or dyaw > 0.25 or a.candidate.family != b.candidate.family or np.any(a.contact != b.contact))


def synthesize_grasps(
    mesh: trimesh.Trimesh, rest_height: float, rng: np.random.Generator, count: int, tries: int = 12, model: HandModel = RIGHT_HAND
) -> list[Grasp]:
    """The ``count`` best-scoring distinct grasps among ``tries`` random candidates, only
    those whose thumb opposes a finger (fewer if not enough candidates qualify)."""
    grasps = [g for c in grasp_candidates(mesh, rest_height, rng, tries) if (g := close_hand(mesh, rest_height, c, model)) is not None]
    return select_grasps([g for g in grasps if g.quality.opposes], count)


def select_grasps(grasps: list[Grasp], count: int) -> list[Grasp]:
    """Greedy best-first choice of up to ``count`` mutually distinct grasps (stable order)."""
    out: list[Grasp] = []
    for g in sorted(grasps, key=lambda g: -g.score):
        if len(out) < count and all(_distinct(g, h) for h in out):
            out.append(g)
    return out
