"""Read joint and body names (and masses) out of a hand model file, without a
simulator: MJCF and URDF with ``xml.etree``, USD with ``pxr`` (usd-core).

Used to validate hand spec files at load time; every failure is a
:class:`~dexplore.assets.hand_errors.HandSpecError` naming the model file.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from dexplore.assets.hand_errors import HandSpecError

MODEL_FORMATS = ("mjcf", "urdf", "usd")
_SUFFIX_FORMAT = {".xml": "mjcf", ".mjcf": "mjcf", ".urdf": "urdf", ".usd": "usd", ".usda": "usd", ".usdc": "usd", ".usdz": "usd"}


@dataclass(frozen=True)
class ModelInfo:
    """Names found in a model file, in file (depth-first) order."""

    path: Path
    format: str
    bodies: tuple[str, ...]
    joints: tuple[str, ...]
    """Every named joint (MJCF/URDF/USD), fixed ones included."""
    joint_types: tuple[str, ...]
    """Per joint: "hinge" | "slide" | "fixed" | "free" | "ball" | "other"."""
    mass: float | None
    """Sum of the explicit masses [kg]; None when the file gives none."""

    @property
    def movable_joints(self) -> tuple[str, ...]:
        return tuple(j for j, t in zip(self.joints, self.joint_types) if t in ("hinge", "slide"))

    def joint_type(self, name: str) -> str:
        return self.joint_types[self.joints.index(name)]


def format_from_suffix(path: Path) -> str | None:
    return _SUFFIX_FORMAT.get(path.suffix.lower())


def _parse_xml(path: Path) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as e:
        raise HandSpecError(f"{path}: unreadable XML ({e})") from e
    except OSError as e:
        raise HandSpecError(f"{path}: cannot read model file ({e.strerror})") from e


def _mjcf(path: Path) -> ModelInfo:
    root = _parse_xml(path)
    if root.tag != "mujoco":
        raise HandSpecError(f"{path}: not an MJCF file (root element <{root.tag}>, expected <mujoco>)")
    world = root.find("worldbody")
    if world is None:
        raise HandSpecError(f"{path}: MJCF has no <worldbody>")
    default_type = "hinge"
    for d in root.iter("default"):
        j = d.find("joint")
        if j is not None and "type" in j.attrib and d.get("class") in (None, "main"):
            default_type = j.get("type")
    bodies, joints, types, mass = [], [], [], 0.0
    has_mass = False

    def walk(el: ET.Element) -> None:
        nonlocal mass, has_mass
        for child in el:
            if child.tag == "body":
                bodies.append(child.get("name", f"body_{len(bodies)}"))
                inertial = child.find("inertial")
                if inertial is not None and "mass" in inertial.attrib:
                    mass += float(inertial.get("mass"))
                    has_mass = True
                walk(child)
            elif child.tag in ("joint", "freejoint"):
                joints.append(child.get("name", f"joint_{len(joints)}"))
                t = "free" if child.tag == "freejoint" else child.get("type", default_type)
                types.append(t if t in ("hinge", "slide", "free", "ball") else "other")
            elif child.tag == "frame":
                walk(child)

    walk(world)
    return ModelInfo(path, "mjcf", tuple(bodies), tuple(joints), tuple(types), mass if has_mass else None)


_URDF_TYPES = {"revolute": "hinge", "continuous": "hinge", "prismatic": "slide", "fixed": "fixed", "floating": "free"}


def _urdf(path: Path) -> ModelInfo:
    root = _parse_xml(path)
    if root.tag != "robot":
        raise HandSpecError(f"{path}: not a URDF file (root element <{root.tag}>, expected <robot>)")
    bodies = [link.get("name") for link in root.findall("link")]
    joints, types = [], []
    masses = [float(m.get("value")) for m in root.findall("link/inertial/mass") if m.get("value") is not None]
    for j in root.findall("joint"):
        name = j.get("name")
        if name is None:
            raise HandSpecError(f"{path}: a <joint> has no name")
        joints.append(name)
        types.append(_URDF_TYPES.get(j.get("type", ""), "other"))
        for tag in ("parent", "child"):
            el = j.find(tag)
            if el is None or el.get("link") not in bodies:
                raise HandSpecError(f"{path}: joint {name!r} has a missing or unknown <{tag}> link")
    return ModelInfo(path, "urdf", tuple(bodies), tuple(joints), tuple(types), sum(masses) if masses else None)


def _usd(path: Path) -> ModelInfo:
    try:
        from pxr import Usd, UsdPhysics
    except ImportError as e:  # pragma: no cover - usd-core is a dependency
        raise HandSpecError(f"{path}: reading USD needs usd-core (pxr): {e}") from e
    if not path.is_file():
        raise HandSpecError(f"{path}: cannot read model file (no such file)")
    try:
        stage = Usd.Stage.Open(str(path))
    except Exception as e:  # pxr raises Tf.ErrorException
        raise HandSpecError(f"{path}: unreadable USD ({e})") from e
    if stage is None:
        raise HandSpecError(f"{path}: unreadable USD")
    bodies, joints, types, mass, has_mass = [], [], [], 0.0, False
    for prim in stage.Traverse():
        if prim.HasAPI(UsdPhysics.RigidBodyAPI):
            bodies.append(prim.GetName())
            if prim.HasAPI(UsdPhysics.MassAPI):
                m = UsdPhysics.MassAPI(prim).GetMassAttr().Get()
                if m:
                    mass += float(m)
                    has_mass = True
        if prim.IsA(UsdPhysics.Joint):
            joints.append(prim.GetName())
            if prim.IsA(UsdPhysics.RevoluteJoint):
                types.append("hinge")
            elif prim.IsA(UsdPhysics.PrismaticJoint):
                types.append("slide")
            elif prim.IsA(UsdPhysics.FixedJoint):
                types.append("fixed")
            else:
                types.append("other")
    return ModelInfo(path, "usd", tuple(bodies), tuple(joints), tuple(types), mass if has_mass else None)


@lru_cache(maxsize=32)
def _read_cached(path: Path, fmt: str, mtime: float) -> ModelInfo:
    return {"mjcf": _mjcf, "urdf": _urdf, "usd": _usd}[fmt](path)


def read_model_info(path: str | Path, fmt: str) -> ModelInfo:
    """Parse ``path`` as ``fmt`` ("mjcf" | "urdf" | "usd"); raises HandSpecError naming the file."""
    path = Path(path)
    if fmt not in MODEL_FORMATS:
        raise HandSpecError(f"{path}: unknown model format {fmt!r} (expected one of {MODEL_FORMATS})")
    if not path.is_file():
        raise HandSpecError(f"{path}: model file not found")
    info = _read_cached(path.resolve(), fmt, path.stat().st_mtime)
    dup = {n for n in info.joints if info.joints.count(n) > 1} | {n for n in info.bodies if info.bodies.count(n) > 1}
    if dup:
        raise HandSpecError(f"{path}: duplicate joint/body names {sorted(dup)}")
    return info
