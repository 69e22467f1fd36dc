"""Procedural builders for the bundled object library: GRAB-like household objects at human
scale, built from surfaces of revolution, swept tubes, convex hulls and manifold3d booleans.

Every builder takes no argument and returns a closed ``trimesh.Trimesh`` in metres, z up, in
its natural resting pose (mugs upright, knives and hammers lying flat); centring on the
volume centroid happens in :mod:`dexplore.assets.objects`. Builders use only fixed numbers,
so the same vertices come out on every run.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import trimesh

SECTIONS = 48
"""Segments around a surface of revolution."""


def _revolve(profile: list[tuple[float, float]] | np.ndarray) -> trimesh.Trimesh:
    """Revolve a (radius, z) profile about the z axis. The profile starts and ends on the
    axis (radius 0) and runs bottom-outward, up the outside, then back in (inside of a cup)."""
    mesh = trimesh.creation.revolve(np.asarray(profile, np.float64), sections=SECTIONS)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def _tube(
    path: np.ndarray, normals: np.ndarray, half_a: np.ndarray, half_b: np.ndarray, ring: int = 24
) -> trimesh.Trimesh:
    """Closed tube along a polyline with elliptical cross-sections.

    Args:
        path: centre line (N, 3) [m].
        normals: unit vectors (N, 3) perpendicular to the path; semi-axis ``half_a`` lies
            along them and ``half_b`` along tangent x normal.
        half_a, half_b: cross-section semi-axes (N,) [m], > 0.
        ring: vertices per cross-section.
    The ends are closed by a fan to the end points of the path.
    """
    tangent = np.gradient(path, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    binormal = np.cross(tangent, normals)
    theta = np.linspace(0.0, 2.0 * np.pi, ring, endpoint=False)
    c, s = np.cos(theta), np.sin(theta)
    rings = (
        path[:, None, :]
        + (half_a[:, None] * c[None, :])[..., None] * normals[:, None, :]
        + (half_b[:, None] * s[None, :])[..., None] * binormal[:, None, :]
    )
    n = len(path)
    vertices = np.concatenate([rings.reshape(-1, 3), path[[0, -1]]])
    faces = []
    for i in range(n - 1):
        for j in range(ring):
            a, b = i * ring + j, i * ring + (j + 1) % ring
            faces += [[a, b, b + ring], [a, b + ring, a + ring]]
    start, end = n * ring, n * ring + 1
    for j in range(ring):
        faces.append([start, (j + 1) % ring, j])
        faces.append([end, (n - 1) * ring + j, (n - 1) * ring + (j + 1) % ring])
    mesh = trimesh.Trimesh(vertices, np.asarray(faces, np.int64), process=True)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def _union(*meshes: trimesh.Trimesh) -> trimesh.Trimesh:
    return trimesh.boolean.union(list(meshes), engine="manifold")


def _difference(a: trimesh.Trimesh, b: trimesh.Trimesh) -> trimesh.Trimesh:
    return trimesh.boolean.difference([a, b], engine="manifold")


def _translate(mesh: trimesh.Trimesh, xyz: tuple[float, float, float]) -> trimesh.Trimesh:
    mesh.apply_translation(xyz)
    return mesh


def _rotate(mesh: trimesh.Trimesh, angle: float, axis: tuple[float, float, float]) -> trimesh.Trimesh:
    mesh.apply_transform(trimesh.transformations.rotation_matrix(angle, axis))
    return mesh


def mug() -> trimesh.Trimesh:
    """Mug ~9 cm tall, 8 cm across, 4 mm wall, with a ring handle on +x."""
    r_out, height, wall, floor = 0.04, 0.09, 0.004, 0.006
    body = trimesh.creation.cylinder(radius=r_out, height=height, sections=SECTIONS)
    body.apply_translation((0, 0, height / 2))
    handle = trimesh.creation.torus(0.026, 0.0065, major_sections=48, minor_sections=16)
    _rotate(handle, np.pi / 2, (1, 0, 0))  # ring in the xz plane
    _translate(handle, (r_out + 0.008, 0, height / 2))
    cavity = trimesh.creation.cylinder(radius=r_out - wall, height=height, sections=SECTIONS)
    cavity.apply_translation((0, 0, floor + height / 2))
    return _difference(_union(body, handle), cavity)


def bottle() -> trimesh.Trimesh:
    """Closed bottle 22 cm tall: 7 cm body, shoulder, 2.6 cm neck with a cap ring."""
    shoulder = [(0.035 * np.cos(t) + 0.0 * t, 0.15 + 0.03 * np.sin(t)) for t in np.linspace(0, np.pi / 2, 8)]
    shoulder = [(max(r, 0.013), z) for r, z in shoulder]
    profile = [(0, 0), (0.032, 0), (0.035, 0.003)] + shoulder[:-1] + [
        (0.013, 0.185), (0.013, 0.205), (0.015, 0.206), (0.015, 0.22), (0, 0.22)
    ]
    return _revolve(profile)


def cylinder() -> trimesh.Trimesh:
    """Solid cylinder, radius 3 cm, 12 cm tall (GRAB cylindermedium-like)."""
    mesh = trimesh.creation.cylinder(radius=0.03, height=0.12, sections=SECTIONS)
    return mesh


def box() -> trimesh.Trimesh:
    """Box 8 x 6 x 5 cm."""
    return trimesh.creation.box(extents=(0.08, 0.06, 0.05))


def sphere() -> trimesh.Trimesh:
    """Sphere of radius 3.5 cm (icosphere, 1280 faces)."""
    return trimesh.creation.icosphere(subdivisions=3, radius=0.035)


def torus() -> trimesh.Trimesh:
    """Torus lying flat: ring radius 4 cm, tube radius 1.2 cm (GRAB torusmedium-like)."""
    return trimesh.creation.torus(0.04, 0.012, major_sections=48, minor_sections=20)


def plate() -> trimesh.Trimesh:
    """Shallow plate 22 cm across, 1.8 cm tall, 4 mm thick."""
    return _revolve([
        (0, 0), (0.07, 0), (0.11, 0.015), (0.11, 0.018), (0.107, 0.018),
        (0.068, 0.004), (0, 0.004),
    ])


def knife() -> trimesh.Trimesh:
    """Table knife lying flat, 21 cm long: a 12 cm blade (2 mm spine thinning to 0.5 mm at the
    edge, tip at +x) on a 9 cm elliptic handle."""
    x = np.linspace(0.0, 0.12, 13)
    width = 0.022 * np.sqrt(np.clip(1.0 - (x / 0.12) ** 4, 0.0, 1.0)) + 0.001
    spine = [(xi, 0.0115, h) for xi in x for h in (-0.001, 0.001)]
    edge = [(xi, 0.0115 - wi, h) for xi, wi in zip(x, width) for h in (-0.00025, 0.00025)]
    blade = trimesh.convex.convex_hull(np.asarray(spine + edge))
    handle = trimesh.creation.cylinder(radius=0.0095, height=0.09, sections=32)
    _rotate(handle, np.pi / 2, (0, 1, 0))
    handle.vertices[:, 2] *= 0.7  # flattened oval grip
    _translate(handle, (-0.044, 0.0, 0.0))
    return _union(blade, handle)


def hammer() -> trimesh.Trimesh:
    """Hammer lying flat: 26 cm handle (radius 1.2 cm) along x, 10 cm steel head along y."""
    handle = trimesh.creation.cylinder(radius=0.012, height=0.26, sections=32)
    _rotate(handle, np.pi / 2, (0, 1, 0))
    head = trimesh.creation.box(extents=(0.028, 0.065, 0.028))
    face = trimesh.creation.cylinder(radius=0.016, height=0.04, sections=32)
    _rotate(face, np.pi / 2, (1, 0, 0))
    _translate(face, (0.0, 0.045, 0.0))
    claw = trimesh.convex.convex_hull(np.asarray(
        [(x, y, z) for x in (-0.014, 0.014) for z in (-0.014, 0.014) for y in (-0.03,)]
        + [(x, -0.06, z) for x in (-0.012, 0.012) for z in (-0.004, 0.004)]
    ))
    head = _union(head, face, claw)
    _translate(head, (0.122, 0.0, 0.0))
    return _union(handle, head)


def banana() -> trimesh.Trimesh:
    """Banana lying on its side: a 100-degree arc of radius 12 cm (~21 cm long), 3.6 cm thick
    in the middle, tapering to blunt ends."""
    angle = np.linspace(-np.radians(50), np.radians(50), 41)
    path = np.stack([0.12 * np.sin(angle), 0.12 * np.cos(angle), np.zeros_like(angle)], axis=1)
    normals = np.stack([np.sin(angle), np.cos(angle), np.zeros_like(angle)], axis=1)
    s = np.linspace(0.0, 1.0, len(angle))
    radius = 0.005 + 0.013 * np.sin(np.pi * s) ** 0.6
    return _tube(path, normals, radius, radius * 0.95)


def cup() -> trimesh.Trimesh:
    """Tapered drinking cup 9.5 cm tall, 5.6 cm across the base, 8 cm at the rim, 3 mm wall."""
    return _revolve([
        (0, 0), (0.028, 0), (0.04, 0.095), (0.037, 0.095), (0.0255, 0.005), (0, 0.005),
    ])


def wine_glass() -> trimesh.Trimesh:
    """Wine glass 19 cm tall: 7 cm foot, 4 mm stem, open bowl 8 cm wide with a 2 mm wall."""
    z = np.linspace(0.085, 0.19, 15)
    t = (z - 0.085) / (0.19 - 0.085)
    r_out = 0.005 + 0.035 * np.sin(np.pi * (0.15 + 0.55 * t)) ** 0.7 * np.clip(t * 4, 0, 1) ** 0.5
    outside = [(r, zi) for r, zi in zip(r_out, z)]
    inside = [(r - 0.002, zi) for r, zi in zip(r_out[::-1], z[::-1]) if r - 0.002 > 0.002 and zi > 0.095]
    profile = [(0, 0), (0.035, 0), (0.035, 0.003), (0.012, 0.007), (0.004, 0.015),
               (0.004, 0.08)] + outside + inside + [(0, 0.095)]
    return _revolve(profile)


def apple() -> trimesh.Trimesh:
    """Apple ~8 cm wide, 7.5 cm tall with dimpled ends and a short stem."""
    phi = np.linspace(0.12, np.pi - 0.12, 30)
    r = 0.04 * np.sin(phi) * (1.0 + 0.06 * np.cos(phi))
    z = -0.036 * np.cos(phi) + 0.004 * np.sin(phi) ** 8
    profile = [(0, -0.030)] + list(zip(r, z)) + [(0.002, 0.031), (0.0015, 0.045), (0, 0.045)]
    return _revolve(profile)


def flashlight() -> trimesh.Trimesh:
    """Flashlight lying on its side along x: 2.8 cm barrel, flaring to a 4.4 cm head, 18 cm long."""
    mesh = _revolve([
        (0, 0), (0.013, 0), (0.014, 0.002), (0.014, 0.13), (0.022, 0.15), (0.022, 0.178),
        (0.02, 0.18), (0, 0.18),
    ])
    return _rotate(mesh, np.pi / 2, (0, 1, 0))


def toothpaste() -> trimesh.Trimesh:
    """Toothpaste tube lying flat along x, 17 cm with cap: round at the cap end, flattened to a
    crimp 4.4 cm wide at the other end."""
    x = np.linspace(0.0, 0.155, 32)
    s = x / 0.155
    path = np.stack([x, np.zeros_like(x), np.zeros_like(x)], axis=1)
    normals = np.tile((0.0, 1.0, 0.0), (len(x), 1))
    width = 0.014 + 0.008 * s
    height = 0.014 * (1.0 - s) ** 0.7 + 0.0015
    body = _tube(path, normals, width, height, ring=32)
    cap = trimesh.creation.cylinder(radius=0.009, height=0.018, sections=32)
    _rotate(cap, np.pi / 2, (0, 1, 0))
    _translate(cap, (-0.008, 0.0, 0.0))
    return _union(body, cap)


SHAPES: dict[str, Callable[[], trimesh.Trimesh]] = {
    "mug": mug,
    "bottle": bottle,
    "cylinder": cylinder,
    "box": box,
    "sphere": sphere,
    "torus": torus,
    "plate": plate,
    "knife": knife,
    "hammer": hammer,
    "banana": banana,
    "cup": cup,
    "wine_glass": wine_glass,
    "apple": apple,
    "flashlight": flashlight,
    "toothpaste": toothpaste,
}
"""Library name -> builder, in the library's stable order."""
