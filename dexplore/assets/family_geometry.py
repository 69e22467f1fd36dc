"""NumPy-only surface builders for the parameterised object families
(:mod:`dexplore.assets.object_families`): solids of revolution, boxes and swept tubes, each
returned as plain (vertices (V, 3) float64 [m], faces (F, 3) int64, outward winding) arrays
together with the point sets whose convex hulls cover it.

No mesh boolean and no trimesh mesh constructor runs here, so the arrays depend only on the
parameters and on NumPy's trigonometry (rounded away by the caller).
"""

from __future__ import annotations

import numpy as np

SECTIONS = 48
"""Segments around a surface of revolution."""

Part = tuple[np.ndarray, np.ndarray, list[np.ndarray]]
"""One closed surface: vertices (V, 3) [m], faces (F, 3), and point sets (P_i, 3) whose
convex hulls together cover the solid."""


def _angles(sections: int = SECTIONS) -> np.ndarray:
    return 2.0 * np.pi * np.arange(sections) / sections


def ring(radius: float, z: float, sections: int = SECTIONS) -> np.ndarray:
    """Points (sections, 3) of a horizontal circle about the z axis [m]."""
    a = _angles(sections)
    return np.stack([radius * np.cos(a), radius * np.sin(a), np.full(sections, float(z))], axis=1)


def revolve(profile, sections: int = SECTIONS) -> tuple[np.ndarray, np.ndarray]:
    """Closed surface of a (radius, z) profile revolved about z. The profile starts and ends
    on the axis (radius 0) and its other points have radius > 0; it runs bottom-outward, up
    the outside and (for a cup) back down the inside, so the solid lies to its right."""
    profile = np.asarray(profile, np.float64)
    if profile[0, 0] != 0.0 or profile[-1, 0] != 0.0 or (profile[1:-1, 0] <= 0.0).any():
        raise ValueError("a revolve profile starts and ends on the axis and stays off it between")
    inner = profile[1:-1]
    m, n = len(inner), sections
    vertices = np.concatenate([[(0.0, 0.0, profile[0, 1])]]
                              + [ring(r, z, n) for r, z in inner]
                              + [[(0.0, 0.0, profile[-1, 1])]])
    j = np.arange(n)
    k = (j + 1) % n
    faces = [np.stack([np.zeros(n, int), 1 + k, 1 + j], axis=1)]
    for i in range(m - 1):
        a, b = 1 + i * n, 1 + (i + 1) * n
        faces += [np.stack([a + j, a + k, b + k], axis=1), np.stack([a + j, b + k, b + j], axis=1)]
    top, last = 1 + m * n, 1 + (m - 1) * n
    faces.append(np.stack([np.full(n, top), last + j, last + k], axis=1))
    return vertices, np.concatenate(faces).astype(np.int64)


def solid_of_revolution(profile) -> Part:
    """A solid profile (radius non-decreasing away from neither end needed) revolved about z;
    covered by one frustum per profile segment with distinct heights (each segment's two
    rings, or the axis point at a pointed end), which are convex and lie on the surface."""
    profile = np.asarray(profile, np.float64)
    vertices, faces = revolve(profile)
    hulls = []
    for (r0, z0), (r1, z1) in zip(profile[:-1], profile[1:]):
        if z1 == z0:
            continue
        pts = [ring(r, z) if r > 0 else np.array([[0.0, 0.0, z]]) for r, z in ((r0, z0), (r1, z1))]
        hulls.append(np.concatenate(pts))
    return vertices, faces, hulls


def merge_slabs(hulls: list[np.ndarray], groups: list[int]) -> list[np.ndarray]:
    """Join consecutive hull point sets: ``groups`` gives how many go into each output set
    (for convex runs of a profile, where one hull covers several frustums exactly)."""
    if sum(groups) != len(hulls):
        raise ValueError(f"groups {groups} do not add up to {len(hulls)} hulls")
    out, i = [], 0
    for g in groups:
        out.append(np.concatenate(hulls[i:i + g]))
        i += g
    return out


def hollow_vessel(r_bottom: float, r_top: float, height: float, wall: float, floor: float,
                  sectors: int = 12) -> Part:
    """An open vessel (cup, mug body, bowl): outer wall from radius ``r_bottom`` at z = 0 to
    ``r_top`` at ``height``, ``wall`` thick, on a ``floor`` thick bottom [m]. Covered by the
    floor disc and ``sectors`` wall sectors (each the hull of its wall points; the inner side
    bulges into the cavity by at most r (1 - cos(pi / sectors)))."""
    def outer(z):
        return r_bottom + (r_top - r_bottom) * z / height

    profile = [(0.0, 0.0), (r_bottom, 0.0), (r_top, height), (r_top - wall, height),
               (outer(floor) - wall, floor), (0.0, floor)]
    vertices, faces = revolve(profile)
    hulls = [np.concatenate([ring(r_bottom, 0.0), ring(outer(floor), floor)])]
    per = SECTIONS // sectors
    a = _angles()
    for s in range(sectors):
        idx = np.arange(s * per, s * per + per + 1) % SECTIONS
        pts = [np.stack([r * np.cos(a[idx]), r * np.sin(a[idx]), np.full(len(idx), z)], axis=1)
               for r, z in ((outer(floor), floor), (r_top, height), (r_top - wall, height),
                            (outer(floor) - wall, floor))]
        hulls.append(np.concatenate(pts))
    return vertices, faces, hulls


def box(extents, centre=(0.0, 0.0, 0.0)) -> Part:
    """An axis-aligned box of ``extents`` (x, y, z) [m] about ``centre``; its own hull."""
    half = 0.5 * np.asarray(extents, np.float64)
    corners = np.array([(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], np.float64)
    vertices = corners * half + np.asarray(centre, np.float64)
    # corner index = 4 x + 2 y + z (bits); each side two triangles, outward
    faces = np.array([
        [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5],  # x- / x+
        [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],  # y- / y+
        [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],  # z- / z+
    ], np.int64)
    return vertices, faces, [vertices.copy()]


def tube(path: np.ndarray, radius: float, groups: list[int], ring_size: int = 16) -> Part:
    """A closed round tube of ``radius`` [m] along a polyline ``path`` (N, 3) lying in the
    xz plane, its ends closed flat. Covered by hulls of consecutive cross-sections:
    ``groups`` (summing to N - 1) gives how many path segments each hull spans."""
    path = np.asarray(path, np.float64)
    tangent = np.gradient(path, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    side = np.array([0.0, 1.0, 0.0])
    normal = np.cross(side, tangent)
    a = 2.0 * np.pi * np.arange(ring_size) / ring_size
    rings = (path[:, None] + radius * np.cos(a)[None, :, None] * normal[:, None]
             + radius * np.sin(a)[None, :, None] * side)
    n = len(path)
    vertices = np.concatenate([rings.reshape(-1, 3), path[[0, -1]]])
    j = np.arange(ring_size)
    k = (j + 1) % ring_size
    faces = []
    for i in range(n - 1):
        p, q = i * ring_size, (i + 1) * ring_size
        faces += [np.stack([p + j, q + k, q + j], axis=1), np.stack([p + j, p + k, q + k], axis=1)]
    start, end = n * ring_size, n * ring_size + 1
    faces.append(np.stack([np.full(ring_size, start), k, j], axis=1))
    faces.append(np.stack([np.full(ring_size, end), (n - 1) * ring_size + j, (n - 1) * ring_size + k], axis=1))
    faces = np.concatenate(faces).astype(np.int64)
    if sum(groups) != n - 1:
        raise ValueError(f"groups {groups} do not add up to {n - 1} path segments")
    hulls, i = [], 0
    for g in groups:
        hulls.append(rings[i:i + g + 1].reshape(-1, 3))
        i += g
    return vertices, faces, hulls


def lay_along_x(part: Part) -> Part:
    """Turn a z-axis part to lie along x (x, y, z) -> (z, y, -x): exact, no trigonometry;
    faces keep their winding (a proper rotation)."""
    vertices, faces, hulls = part
    turn = lambda p: np.stack([p[:, 2], p[:, 1], -p[:, 0]], axis=1)  # noqa: E731
    return turn(vertices), faces, [turn(h) for h in hulls]


def shift(part: Part, offset) -> Part:
    """``part`` translated by ``offset`` (3,) [m]."""
    vertices, faces, hulls = part
    o = np.asarray(offset, np.float64)
    return vertices + o, faces, [h + o for h in hulls]


def combine(*parts: Part) -> Part:
    """Several closed surfaces as one vertex / face list (the components may touch or
    overlap slightly; each stays closed, so the whole is watertight)."""
    vertices, faces, hulls, base = [], [], [], 0
    for v, f, h in parts:
        vertices.append(v)
        faces.append(f + base)
        hulls += h
        base += len(v)
    return np.concatenate(vertices), np.concatenate(faces), hulls
