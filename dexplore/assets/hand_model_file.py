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
    mimics: tuple[tuple[str, str, float, float], ...] = ()
    """URDF ``<mimic>`` tags: (joint, driver, multiplier, offset) [rad or m], file order."""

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
    compiler = root.find("compiler")
    meshdir = path.parent / (compiler.get("meshdir", "") if compiler is not None else "")
    for mesh in root.findall("asset/mesh"):
        f = mesh.get("file")
        if f is not None and not (Path(f) if Path(f).is_absolute() else meshdir / f).is_file():
            raise HandSpecError(f"{path}: mesh {mesh.get('name', f)!r}: mesh file {f!r} not found")
    return ModelInfo(path, "mjcf", tuple(bodies), tuple(joints), tuple(types), mass if has_mass else None)


_URDF_TYPES = {"revolute": "hinge", "continuous": "hinge", "prismatic": "slide", "fixed": "fixed", "floating": "free"}


def _urdf(path: Path) -> ModelInfo:
    root = _parse_xml(path)
    if root.tag != "robot":
        raise HandSpecError(f"{path}: not a URDF file (root element <{root.tag}>, expected <robot>)")
    bodies = [link.get("name") for link in root.findall("link")]
    joints, types = [], []
    masses = [float(m.get("value")) for m in root.findall("link/inertial/mass") if m.get("value") is not None]
    mimics = []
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
        m = j.find("mimic")
        if m is not None:
            try:
                mimics.append((name, m.get("joint"), float(m.get("multiplier", 1.0)), float(m.get("offset", 0.0))))
            except ValueError:
                raise HandSpecError(f"{path}: joint {name!r}: <mimic> multiplier/offset are not numbers") from None
            if m.get("joint") is None:
                raise HandSpecError(f"{path}: joint {name!r}: <mimic> names no joint")
    for link in root.findall("link"):
        for mesh in link.findall("collision/geometry/mesh"):
            _check_mesh_file(path, link.get("name"), mesh.get("filename"))
    return ModelInfo(path, "urdf", tuple(bodies), tuple(joints), tuple(types), sum(masses) if masses else None,
                     tuple(mimics))


def resolve_urdf_mesh(urdf: Path, filename: str) -> Path | None:
    """The file a URDF mesh ``filename`` names: a plain path (relative to the URDF's folder),
    ``file://`` (absolute), or ``package://<pkg>/<rest>``, looked up as ``<dir>/<pkg>/<rest>`` and
    ``<dir>/<rest>`` for every folder ``<dir>`` above the URDF (ROS packages and the usual
    copies beside them). None when no such file exists."""
    if filename.startswith("file://"):
        p = Path(filename[len("file://"):])
        return p if p.is_file() else None
    if filename.startswith("package://"):
        pkg, _, rest = filename[len("package://"):].partition("/")
        for d in urdf.resolve().parents:
            for cand in (d / pkg / rest, d / rest):
                if cand.is_file():
                    return cand
        return None
    p = Path(filename)
    p = p if p.is_absolute() else urdf.parent / p
    return p if p.is_file() else None


def _check_mesh_file(path: Path, link: str | None, filename: str | None) -> None:
    """A collision mesh that is not there would drop the link's colliders: refuse it."""
    if not filename:
        raise HandSpecError(f"{path}: link {link!r}: a collision <mesh> has no filename")
    if resolve_urdf_mesh(path, filename) is None:
        raise HandSpecError(f"{path}: link {link!r}: collision mesh file {filename!r} not found")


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
