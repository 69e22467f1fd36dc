"""A URDF view of a hand spec's model: the kinematic tree below the root body, for URDF-only tools
(dex-retargeting through pinocchio).

The view is written from the model itself, never from a vendor file:

- MJCF (the bundled hands): the model is compiled with MuJoCo and every body below
  ``spec.root_body`` becomes a link (pose in its parent, mass and principal inertia), every
  hinge/slide joint a revolute/prismatic URDF joint (axis, range), a body without a joint a
  fixed joint. The wrist joints are left out: the root link is the palm frame itself.
- URDF (a user's hand): the file's links and joints, with its visual and collision elements
  dropped (kinematics only, so no mesh path has to resolve).
- USD: refused (:class:`HandSpecError` naming the spec), as dex-retargeting reads URDF only.

Every spec mimic joint carries ``<mimic joint=driver multiplier offset>``, and every keypoint of
``spec.keypoints`` a fixed child link (:func:`keypoint_link`) at its body offset, so that
position retargeting can target the keypoints of mapping M by link name.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from dexplore.assets.hand_errors import HandSpecError
from dexplore.assets.hand_spec import HandSpec

__all__ = ["urdf_view", "write_urdf_view", "keypoint_link"]

_EFFORT_DEFAULT = 10.0  # [N m]; URDF needs one, retargeting ignores it
_VELOCITY = 10.0  # [rad/s]


def keypoint_link(spec: HandSpec, name: str) -> str:
    """The URDF view's link of keypoint ``name``: ``kp_<name>`` (a name no model body needs)."""
    if name not in {k.name for k in spec.keypoints}:
        raise HandSpecError(f"{spec.spec_path or spec.model_path}: no keypoint named {name!r}")
    return f"kp_{name}"


def _fmt(v) -> str:
    return " ".join(f"{float(x):.10g}" for x in np.atleast_1d(v))


def _rpy(quat_wxyz) -> np.ndarray:
    """MuJoCo quaternion -> URDF rpy (extrinsic x, y, z)."""
    import warnings

    from scipy.spatial.transform import Rotation

    w, x, y, z = quat_wxyz
    with warnings.catch_warnings():  # at pitch +-pi/2 scipy warns; the angles it returns still give the rotation
        warnings.simplefilter("ignore", UserWarning)
        return Rotation.from_quat([x, y, z, w]).as_euler("xyz")


def _origin(parent: ET.Element, xyz, rpy=(0.0, 0.0, 0.0)) -> None:
    ET.SubElement(parent, "origin", xyz=_fmt(xyz), rpy=_fmt(rpy))


def _add_keypoints_and_mimic(robot: ET.Element, spec: HandSpec, links: set[str]) -> None:
    for k in spec.keypoints:
        link = keypoint_link(spec, k.name)
        if link in links:
            raise HandSpecError(f"{spec.model_path}: the model already has a link {link!r}; the URDF view "
                                f"names keypoint {k.name!r} so")
        ET.SubElement(robot, "link", name=link)
        j = ET.SubElement(robot, "joint", name=f"{link}_joint", type="fixed")
        _origin(j, k.offset)
        ET.SubElement(j, "parent", link=k.body)
        ET.SubElement(j, "child", link=link)
    joints = {j.get("name"): j for j in robot.findall("joint")}
    for m in spec.mimic_joints:
        j = joints[m.joint]
        for old in j.findall("mimic"):
            j.remove(old)
        ET.SubElement(j, "mimic", joint=m.driver, multiplier=repr(float(m.multiplier)), offset=repr(float(m.offset)))


def _from_mjcf(spec: HandSpec) -> ET.Element:
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(spec.model_path))
    name = lambda kind, i: mujoco.mj_id2name(m, kind, i)  # noqa: E731
    root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, spec.root_body)
    robot = ET.Element("robot", name=f"{spec.name}_view")
    below = {root}
    links: set[str] = set()
    for b in range(m.nbody):
        if b != root and int(m.body_parentid[b]) not in below:
            continue
        below.add(b)
        body = name(mujoco.mjtObj.mjOBJ_BODY, b)
        links.add(body)
        link = ET.SubElement(robot, "link", name=body)
        if m.body_mass[b] > 0:
            inertial = ET.SubElement(link, "inertial")
            _origin(inertial, m.body_ipos[b], _rpy(m.body_iquat[b]))
            ET.SubElement(inertial, "mass", value=repr(float(m.body_mass[b])))
            ixx, iyy, izz = (float(v) for v in m.body_inertia[b])
            ET.SubElement(inertial, "inertia", ixx=repr(ixx), iyy=repr(iyy), izz=repr(izz), ixy="0", ixz="0", iyz="0")
        if b == root:
            continue
        jn, j0 = int(m.body_jntnum[b]), int(m.body_jntadr[b])
        if jn > 1:
            raise HandSpecError(f"{spec.model_path}: body {body!r} has {jn} joints; the URDF view needs at most one "
                                f"joint per body below the root")
        parent = name(mujoco.mjtObj.mjOBJ_BODY, int(m.body_parentid[b]))
        if jn == 0:
            joint = ET.SubElement(robot, "joint", name=f"{body}_weld", type="fixed")
        else:
            jtype = int(m.jnt_type[j0])
            jname = name(mujoco.mjtObj.mjOBJ_JOINT, j0)
            if jtype not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                raise HandSpecError(f"{spec.model_path}: joint {jname!r} is neither a hinge nor a slide")
            if np.linalg.norm(m.jnt_pos[j0]) > 1e-9:
                raise HandSpecError(f"{spec.model_path}: joint {jname!r} is not at its body's origin; the URDF view "
                                    f"puts each joint at its child link's frame")
            joint = ET.SubElement(robot, "joint", name=jname,
                                  type="revolute" if jtype == mujoco.mjtJoint.mjJNT_HINGE else "prismatic")
        _origin(joint, m.body_pos[b], _rpy(m.body_quat[b]))
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=body)
        if jn == 1:
            ET.SubElement(joint, "axis", xyz=_fmt(m.jnt_axis[j0]))
            lo, hi = (m.jnt_range[j0] if m.jnt_limited[j0] else (-math.pi, math.pi))
            ET.SubElement(joint, "limit", lower=repr(float(lo)), upper=repr(float(hi)),
                          effort=repr(float(spec.finger_effort_limit or _EFFORT_DEFAULT)), velocity=repr(_VELOCITY))
    _add_keypoints_and_mimic(robot, spec, links)
    return robot


def _from_urdf(spec: HandSpec) -> ET.Element:
    robot = ET.parse(spec.model_path).getroot()
    for link in robot.findall("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    _add_keypoints_and_mimic(robot, spec, {lk.get("name") for lk in robot.findall("link")})
    return robot


def urdf_view(spec: HandSpec) -> str:
    """The URDF text of ``spec``'s hand below its root body (see the module docstring).

    Raises :class:`HandSpecError` (naming the spec or model file) for a USD model or a tree the
    view cannot express."""
    if spec.model_format == "mjcf":
        robot = _from_mjcf(spec)
    elif spec.model_format == "urdf":
        robot = _from_urdf(spec)
    else:
        raise HandSpecError(f"{spec.spec_path or spec.model_path}: hand {spec.name!r} has a {spec.model_format} "
                            f"model; a URDF view (needed by dex-retargeting) is written from MJCF or URDF models only")
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def write_urdf_view(spec: HandSpec, path: str | Path) -> Path:
    """Write :func:`urdf_view` to ``path``; returns it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(urdf_view(spec))
    return path
