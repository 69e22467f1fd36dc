"""Parameterised object families: boxes, cylinders and discs, rods, capsules, ellipsoids,
bottles, cups and bowls, mugs with a handle, screwdrivers, hammers and spatulas, at many
sizes and aspect ratios (:data:`FAMILY_OBJECTS`, 55 objects), for corpora larger than the
15-object library.

Each object is built on load from its parameters with NumPy only
(:mod:`dexplore.assets.family_geometry`: no mesh boolean, no CoACD), in well under a second,
and comes with its convex decomposition from the family itself (a box is one hull, a mug its
floor, wall sectors and handle segments), so it is the same on every machine: vertices are
centred on the volume centroid and rounded to 1 nm, which absorbs last-bit differences of
the trigonometry between platforms. :func:`family_digest` hashes the exact result.

Names are ``<family>_<sizes in mm>``, e.g. ``mug_r40_h90``. Frame as for every object:
metres, origin at the volume centroid, z up, natural resting pose (lying objects along x).
Multi-part objects (mugs, hammers, spatulas, screwdrivers are one piece) are closed
components that touch with under 1 mm of overlap.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass

import numpy as np
import trimesh

from dexplore.assets import family_geometry as g

Hull = tuple[np.ndarray, np.ndarray]
"""One convex piece: vertices (V, 3) float32 [m], faces (F, 3) int32, outward winding."""

GRID = 1e-9
"""Vertex rounding grid [m]."""


def _box(x, y, z):
    return g.box((x, y, z))


def _cylinder(r, h):
    return g.solid_of_revolution([(0, 0), (r, 0), (r, h), (0, h)])


def _rod(r, length):
    return g.lay_along_x(_cylinder(r, length))


def _capsule(r, length):
    """Lying capsule: a cylinder with hemispherical ends, ``length`` overall [m]."""
    t = np.linspace(-0.5 * np.pi, 0.0, 7)
    straight = length - 2 * r
    bottom = [(r * np.cos(a), r + r * np.sin(a)) for a in t]
    top = [(r * np.cos(a), r + straight - r * np.sin(a)) for a in t[::-1]]
    vertices, faces, _ = g.solid_of_revolution([(0.0, 0.0)] + bottom[1:] + top[:-1] + [(0.0, length)])
    return g.lay_along_x((vertices, faces, [vertices.copy()]))


def _ellipsoid(a, b, c):
    t = np.linspace(-0.5 * np.pi, 0.5 * np.pi, 17)
    profile = [(0.0, -c)] + [(np.cos(u), c * np.sin(u)) for u in t[1:-1]] + [(0.0, c)]
    vertices, faces = g.revolve(profile)
    vertices = vertices * np.array([a, b, 1.0])
    return vertices, faces, [vertices.copy()]


def _bottle(r, body, neck_r, height):
    """Bottle: body of radius ``r`` up to ``body``, a rounded shoulder to the neck, a neck of
    radius ``neck_r`` with a cap ring, ``height`` overall [m]."""
    shoulder_top = body + 0.55 * (height - body)
    t = np.linspace(0.0, 0.5 * np.pi, 5)[1:-1]
    shoulder = [(neck_r + (r - neck_r) * np.cos(a), body + (shoulder_top - body) * np.sin(a)) for a in t]
    profile = ([(0, 0), (r - 0.003, 0), (r, 0.003), (r, body)] + shoulder
               + [(neck_r, shoulder_top), (neck_r, height - 0.014), (neck_r + 0.002, height - 0.013),
                  (neck_r + 0.002, height), (0, height)])
    vertices, faces, slabs = g.solid_of_revolution(profile)
    # the convex runs: base + body, the shoulder, the neck, the cap
    return vertices, faces, g.merge_slabs(slabs, [2, 4, 1, 2])


def _vessel(r_bottom, r_top, height):
    return g.hollow_vessel(r_bottom, r_top, height, wall=0.004, floor=0.006)


def _mug(r, height, reach, span):
    """Mug: a straight vessel with a round handle on +x reaching ``reach`` out from the wall
    over ``span`` of its height [m]."""
    body = _vessel(r, r, height)
    zc = 0.5 * height
    angles = np.linspace(-0.5 * np.pi, 0.5 * np.pi, 9)
    arc = np.stack([r + reach * np.cos(angles), np.zeros_like(angles), zc + 0.5 * span * np.sin(angles)], axis=1)
    inset = np.array([[r - 0.001, 0.0, zc - 0.5 * span]])
    path = np.concatenate([inset, arc, inset * [1, 1, 0] + [0, 0, zc + 0.5 * span]])
    handle = g.tube(path, 0.0065, [3, 2, 2, 3])
    return g.combine(body, handle)


def _screwdriver(handle_r, handle_len, shaft_r, shaft_len):
    """Screwdriver lying along x: a grip with rounded ends and a thin shaft."""
    hl, sl = handle_len, shaft_len
    profile = [(0, 0), (handle_r - 0.003, 0), (handle_r, 0.004), (handle_r, hl - 0.006),
               (handle_r - 0.004, hl), (shaft_r, hl), (shaft_r, hl + sl - 0.004),
               (0.6 * shaft_r, hl + sl), (0, hl + sl)]
    vertices, faces, slabs = g.solid_of_revolution(profile)
    return g.lay_along_x((vertices, faces, g.merge_slabs(slabs, [3, 2])))


def _hammer(handle_r, handle_len, head_x, head_y, head_z):
    """Hammer lying flat: handle along x, a box head across it (y) at the -x end."""
    handle = _rod(handle_r, handle_len)  # x in [0, handle_len]
    head = g.box((head_x, head_y, head_z), centre=(0.0005 - 0.5 * head_x, 0.0, 0.0))
    return g.combine(handle, head)


def _spatula(handle_r, handle_len, blade_len, blade_w, blade_t):
    """Spatula lying flat: a round handle along x and a thin flat blade beyond its -x end,
    both on the table."""
    handle = _rod(handle_r, handle_len)  # x in [0, handle_len]
    blade = g.box((blade_len, blade_w, blade_t), centre=(0.0005 - 0.5 * blade_len, 0.0, blade_t / 2 - handle_r))
    return g.combine(handle, blade)


FAMILIES = {
    "box": _box, "cylinder": _cylinder, "rod": _rod, "capsule": _capsule,
    "ellipsoid": _ellipsoid, "bottle": _bottle, "cup": _vessel, "mug": _mug,
    "screwdriver": _screwdriver, "hammer": _hammer, "spatula": _spatula,
}
"""Family -> builder(parameters in metres) -> (vertices, faces, hull point sets)."""

_MM = {
    # family: (name pattern, parameter sets in mm)
    "box": ("box_{}x{}x{}", [(60, 60, 60), (100, 50, 40), (120, 80, 30), (70, 40, 50), (90, 90, 45),
                             (50, 30, 80), (160, 45, 40), (140, 70, 15), (200, 130, 25), (45, 45, 100)]),
    "cylinder": ("cylinder_r{}_h{}", [(25, 80), (35, 150), (45, 100), (20, 180), (60, 40), (90, 15), (70, 12)]),
    "rod": ("rod_r{}_l{}", [(8, 200), (12, 250), (15, 160), (10, 300)]),
    "capsule": ("capsule_r{}_l{}", [(20, 120), (30, 150), (20, 160), (25, 200)]),
    "ellipsoid": ("ellipsoid_{}x{}x{}", [(50, 35, 30), (60, 30, 30), (30, 30, 45), (45, 45, 25), (70, 40, 20),
                                         (40, 40, 40)]),
    "bottle": ("bottle_r{}_h{}", [(35, 150, 13, 220), (30, 120, 10, 180), (40, 160, 15, 250), (25, 100, 9, 150),
                                  (45, 130, 18, 200)]),
    "cup": ("cup_r{}_h{}", [(28, 40, 95), (30, 30, 80), (35, 45, 110), (25, 38, 70), (50, 75, 55)]),
    "mug": ("mug_r{}_h{}", [(40, 90, 25, 55), (35, 80, 22, 50), (45, 100, 28, 65), (38, 110, 25, 70),
                            (50, 75, 22, 45)]),
    "screwdriver": ("screwdriver_l{}", [(14, 100, 4, 100), (12, 80, 3, 70), (16, 110, 4, 130)]),
    "hammer": ("hammer_l{}", [(12, 260, 28, 100, 28), (10, 200, 22, 80, 22), (14, 300, 32, 120, 32)]),
    "spatula": ("spatula_l{}", [(8, 150, 90, 50, 3), (10, 130, 70, 60, 4), (7, 120, 100, 40, 3)]),
}

_NAME_FIELDS = {"bottle": (0, 3), "cup": (1, 2), "mug": (0, 1), "screwdriver": ((1, 3),),
                "hammer": (1,), "spatula": ((1, 2),)}
"""Which parameters a name shows (a pair: their sum), where not all of them."""


def _name(family: str, pattern: str, mm: tuple) -> str:
    fields = _NAME_FIELDS.get(family)
    if fields is None:
        shown = mm
    else:
        shown = tuple(sum(mm[i] for i in f) if isinstance(f, tuple) else mm[f] for f in fields)
    return pattern.format(*(f"{v:03d}" for v in shown))


@dataclass(frozen=True)
class FamilyObject:
    """One member of a family: its name, family and parameters."""

    name: str
    family: str
    params_mm: tuple[int, ...]
    """Builder parameters [mm], in the builder's argument order."""


FAMILY_OBJECTS: dict[str, FamilyObject] = {
    o.name: o for family, (pattern, grid) in _MM.items()
    for o in (FamilyObject(_name(family, pattern, mm), family, tuple(mm)) for mm in grid)
}
"""Name -> object, family by family in :data:`FAMILIES` order."""

UNSEEN_OBJECTS = tuple(
    [o.name for o in FAMILY_OBJECTS.values() if o.family == f][-1] for f in FAMILIES
)
"""The held-out objects of the large corpus: the last member of every family."""


def family_object_names() -> list[str]:
    """Names of every family object, in :data:`FAMILY_OBJECTS` order."""
    return list(FAMILY_OBJECTS)


def _centroid(vertices: np.ndarray, faces: np.ndarray) -> tuple[float, np.ndarray]:
    """Volume [m^3] and volume centroid (3,) of a closed outward surface (divergence theorem)."""
    tri = vertices[faces]
    vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
    return float(vol.sum()), (vol[:, None] * tri.sum(axis=1) / 4.0).sum(axis=0) / vol.sum()


@functools.lru_cache(maxsize=None)
def _build(name: str) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, ...]]:
    obj = FAMILY_OBJECTS.get(name)
    if obj is None:
        raise KeyError(f"unknown family object {name!r}")
    vertices, faces, point_sets = FAMILIES[obj.family](*(p / 1000.0 for p in obj.params_mm))
    volume, centre = _centroid(vertices, faces)
    if not volume > 0:
        raise ValueError(f"family object {name!r}: the surface is not outward (volume {volume})")
    snap = lambda p: np.round((p - centre) / GRID) * GRID + 0.0  # noqa: E731  (+0.0 folds -0.0)
    vertices = snap(vertices)
    vertices.setflags(write=False)
    faces.setflags(write=False)
    hulls = tuple(snap(p) for p in point_sets)
    return vertices, faces, hulls


def family_mesh(name: str) -> trimesh.Trimesh:
    """The watertight surface of a family object in the object frame [m] (a fresh copy).

    Raises:
        KeyError: not a family object name.
    """
    vertices, faces, _ = _build(name)
    return trimesh.Trimesh(vertices.copy(), faces.copy(), process=False)


def family_hulls(name: str) -> list[Hull]:
    """The family's convex decomposition of ``name``: each piece the convex hull (qhull,
    outward winding) of the surface points the family gives for it, object frame [m].

    Raises:
        KeyError: not a family object name.
    """
    out = []
    for points in _build(name)[2]:
        hull = trimesh.convex.convex_hull(points)
        out.append((np.asarray(hull.vertices, np.float32), np.asarray(hull.faces, np.int32)))
    return out


def family_digest(name: str) -> str:
    """SHA-256 (hex) of the exact surface arrays and hull point sets of ``name``."""
    vertices, faces, hulls = _build(name)
    digest = hashlib.sha256(b"dexplore-family-object-v1")
    for a in (vertices, faces, *hulls):
        a = np.ascontiguousarray(a, "<f8" if a.dtype.kind == "f" else "<i8")
        digest.update(np.asarray(a.shape, "<i8").tobytes())
        digest.update(a.tobytes())
    return digest.hexdigest()
