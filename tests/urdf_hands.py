"""Test helper: a stock-style URDF hand written from our own bundled MJCF (no vendor files).

``urdf_from_mjcf`` walks a bundled hand MJCF from its root body, drops the 6 wrist joints
and the root's rest rotation (so the URDF rests as vendors' do: the root frame at the world
origin, fingers along +z), and writes every body as a link (its inertial, its boxes and
capsules as collisions; ``split`` cuts every box into that many slabs along its longest axis,
a many-shape hand of the same geometry), every hinge as a revolute joint, with ``<mimic>``
tags from ``mimic`` ({joint: (driver, multiplier, offset)}).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation


def _vec(s: str | None, n: int = 3, default: float = 0.0) -> np.ndarray:
    return np.array([float(v) for v in s.split()]) if s else np.full(n, default)


def _rpy(R: np.ndarray) -> str:
    return " ".join(f"{v:.9g}" for v in Rotation.from_matrix(R).as_euler("xyz"))  # URDF rpy = extrinsic xyz


def _origin(pos, R=None) -> str:
    rpy = f' rpy="{_rpy(R)}"' if R is not None else ""
    return f'<origin xyz="{" ".join(f"{v:.9g}" for v in pos)}"{rpy}/>'


def _collisions(body: ET.Element, split: int) -> list[str]:
    out = []
    for g in body.findall("geom"):
        kind = g.get("type", "sphere")
        if kind == "box":
            pos, half = _vec(g.get("pos")), _vec(g.get("size"))
            R = Rotation.from_quat(np.roll(_vec(g.get("quat"), 4), -1)).as_matrix() if g.get("quat") else None
            ax = int(np.argmax(half))
            piece = half.copy()
            piece[ax] = half[ax] / split
            for k in range(split):
                local = np.zeros(3)
                local[ax] = -half[ax] + (2 * k + 1) * piece[ax]
                c = pos + (R @ local if R is not None else local)
                out.append(f"<collision>{_origin(c, R)}<geometry><box size=\"{' '.join(f'{2 * v:.9g}' for v in piece)}\"/>"
                           "</geometry></collision>")
        elif kind == "capsule":
            a, b = np.split(_vec(g.get("fromto"), 6), 2)
            r = float(g.get("size").split()[0])
            d = b - a
            length = float(np.linalg.norm(d))
            R = Rotation.align_vectors([d / length], [[0.0, 0.0, 1.0]])[0].as_matrix()
            out.append(f'<collision>{_origin((a + b) / 2, R)}<geometry><capsule radius="{r:.9g}" length="{length:.9g}"/>'
                       "</geometry></collision>")
        elif kind == "sphere":
            out.append(f'<collision>{_origin(_vec(g.get("pos")))}<geometry><sphere radius="{g.get("size").split()[0]}"/>'
                       "</geometry></collision>")
    return out


def _inertial(body: ET.Element) -> str:
    i = body.find("inertial")
    if i is None:
        return ""
    xx, yy, zz, xy, xz, yz = _vec(i.get("fullinertia"), 6)
    return (f'<inertial>{_origin(_vec(i.get("pos")))}<mass value="{i.get("mass")}"/>'
            f'<inertia ixx="{xx:.9g}" iyy="{yy:.9g}" izz="{zz:.9g}" ixy="{xy:.9g}" ixz="{xz:.9g}" iyz="{yz:.9g}"/></inertial>')


def urdf_from_mjcf(mjcf: Path, out: Path, *, mimic: dict[str, tuple[str, float, float]] | None = None,
                   split: int = 1, collision_mesh: str | None = None) -> Path:
    """Write ``out`` (a URDF) from the bundled hand MJCF ``mjcf``; returns ``out``.
    ``collision_mesh``: also give the root link a mesh collision with this file name."""
    mimic = mimic or {}
    root = ET.parse(mjcf).getroot().find("worldbody").find("body")
    links, joints = [], []

    def link(body: ET.Element) -> None:
        name = body.get("name")
        cols = _collisions(body, split)
        if collision_mesh is not None and body is root:
            cols.append(f'<collision><geometry><mesh filename="{collision_mesh}"/></geometry></collision>')
        links.append(f'<link name="{name}">{_inertial(body)}{"".join(cols)}</link>')
        for child in body.findall("body"):
            j = child.find("joint")
            q = _vec(child.get("quat"), 4) if child.get("quat") else np.array([1.0, 0, 0, 0])
            R = Rotation.from_quat(np.roll(q, -1)).as_matrix()
            lo, hi = _vec(j.get("range"), 2)
            m = ""
            if j.get("name") in mimic:
                drv, mult, off = mimic[j.get("name")]
                m = f'<mimic joint="{drv}" multiplier="{mult}" offset="{off}"/>'
            joints.append(f'<joint name="{j.get("name")}" type="revolute"><parent link="{name}"/>'
                          f'<child link="{child.get("name")}"/>{_origin(_vec(child.get("pos")), R)}'
                          f'<axis xyz="{j.get("axis")}"/><limit lower="{lo}" upper="{hi}" effort="10" velocity="3"/>{m}</joint>')
            link(child)

    link(root)
    out.write_text(f'<robot name="{mjcf.stem}_urdf">\n' + "\n".join(links + joints) + "\n</robot>\n")
    return out
