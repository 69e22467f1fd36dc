"""Hand spec files (TOML or YAML): bring your own URDF / MJCF / USD hand.

Schema (TOML shown; YAML uses the same keys)::

    name = "myhand"
    model = "myhand.urdf"          # relative to this spec file (or absolute)
    format = "urdf"                # optional: inferred from the suffix (.xml/.mjcf, .urdf, .usd*)
    side = "right"
    root_body = "base_link"
    wrist_joints = ["wx", "wy", "wz", "wrx", "wry", "wrz"]   # optional; omit => the sim adds them
    wrist_rest_quat = [0, 0.7071068, 0, 0.7071068]  # optional, only without wrist_joints: root
                                   # orientation (xyzw) at zero wrist coordinates (default: the model's)
    actuated_joints = ["j1", "j2"]   # action order
    wrist_gains = [1000.0, 30.0, 20.0, 1.0]   # kp_lin [N/m], kd_lin [N s/m], kp_ang [N m/rad], kd_ang
    finger_gains = [100.0, 10.0]              # kp [N m/rad], kd [N m s/rad]
    finger_effort_limit = 1.0                 # optional: finger torque limit [N m]
    fingertips = ["index_tip"]                # names of keypoints below
    contact_bodies = ["base_link", "l1", "l2"]
    mano_wrist_to_root = [0, 0, 0, 0, 0, 0, 1]  # root pose in the MANO wrist frame (pos, quat xyzw)

    [[mimic]]                                  # zero or more (``mimic = []`` for none); left out:
                                               # the URDF's own <mimic> tags (none for MJCF / USD)
    joint = "j3"
    driver = "j2"
    multiplier = 1.0
    offset = 0.0

    [[keypoints]]                              # mapping M; must include mano_index 0 (wrist)
    name = "wrist"
    body = "base_link"
    offset = [0.0, 0.0, 0.0]
    mano_index = 0

Without ``wrist_joints`` (a stock URDF / MJCF / USD hand with a fixed or free root) the
simulation adds the wrist itself: 3 slides then 3 hinges about x, y, z of the rest frame
(``wrist_rest_quat``), carrying ``root_body``. A URDF's ``<mimic>`` tags are read and must match
the spec's ``mimic`` entries (joint, driver, multiplier, offset); every collision mesh file
the model names must exist.

Every problem (unreadable file, missing field, unknown joint or body, bad mimic
target...) raises :class:`HandSpecError` with the spec file's path in the message.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from dexplore.assets.hand_model_file import format_from_suffix, read_model_info
from dexplore.assets.hand_errors import HandSpecError
from dexplore.assets.hand_spec import HandSpec, Keypoint, MimicJoint

REQUIRED = ("name", "model", "side", "root_body", "actuated_joints", "wrist_gains", "finger_gains",
            "fingertips", "keypoints", "contact_bodies", "mano_wrist_to_root")
OPTIONAL = ("format", "wrist_joints", "description", "notes", "finger_effort_limit", "mimic", "wrist_rest_quat")


def _read(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text()
    except OSError as e:
        raise HandSpecError(f"{path}: cannot read spec file ({e.strerror})") from e
    suffix = path.suffix.lower()
    try:
        if suffix == ".toml":
            data = tomllib.loads(text)
        elif suffix in (".yaml", ".yml"):
            import yaml

            data = yaml.safe_load(text)
        else:
            raise HandSpecError(f"{path}: spec file must end in .toml, .yaml or .yml")
    except (tomllib.TOMLDecodeError, ValueError) as e:
        if isinstance(e, HandSpecError):
            raise
        raise HandSpecError(f"{path}: unreadable spec file ({e})") from e
    except Exception as e:  # yaml.YAMLError
        raise HandSpecError(f"{path}: unreadable spec file ({e})") from e
    if not isinstance(data, dict):
        raise HandSpecError(f"{path}: spec file must hold a table/mapping at the top level")
    return data


def _strs(path: Path, data: dict, key: str) -> tuple[str, ...]:
    v = data[key]
    if not isinstance(v, list) or not all(isinstance(s, str) for s in v):
        raise HandSpecError(f"{path}: {key!r} must be a list of names")
    return tuple(v)


def _floats(path: Path, v: Any, key: str, n: int) -> tuple[float, ...]:
    if not isinstance(v, list) or len(v) != n or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        raise HandSpecError(f"{path}: {key!r} must be a list of {n} numbers; got {v!r}")
    return tuple(float(x) for x in v)


def _table(path: Path, entry: Any, key: str, fields: tuple[str, ...]) -> dict:
    if not isinstance(entry, dict):
        raise HandSpecError(f"{path}: each {key!r} entry must be a table/mapping")
    missing = [k for k in fields if k not in entry]
    if missing:
        raise HandSpecError(f"{path}: a {key!r} entry ({entry.get('name', entry.get('joint', '?'))!r}) lacks {missing}")
    return entry


def parse_hand_spec(path: str | Path) -> HandSpec:
    """Build a HandSpec from a spec file, without checking it (see :func:`load_hand_spec`)."""
    path = Path(path).resolve()
    data = _read(path)
    missing = [k for k in REQUIRED if k not in data]
    if missing:
        raise HandSpecError(f"{path}: missing required field(s) {missing}")
    unknown = sorted(set(data) - set(REQUIRED) - set(OPTIONAL))
    if unknown:
        raise HandSpecError(f"{path}: unknown field(s) {unknown}")
    if not isinstance(data["model"], str):
        raise HandSpecError(f"{path}: 'model' must be a path string")
    model = Path(data["model"])
    model = (model if model.is_absolute() else path.parent / model).resolve()
    fmt = data.get("format") or format_from_suffix(model)
    if fmt is None:
        raise HandSpecError(f"{path}: cannot infer the model format from {model.name!r}; set format = mjcf|urdf|usd")
    keypoints = []
    for e in data["keypoints"] if isinstance(data["keypoints"], list) else [None]:
        e = _table(path, e, "keypoints", ("name", "body", "offset", "mano_index"))
        if not isinstance(e["mano_index"], int):
            raise HandSpecError(f"{path}: keypoint {e['name']!r}: mano_index must be an integer")
        keypoints.append(Keypoint(str(e["name"]), str(e["body"]), _floats(path, e["offset"], f"keypoint {e['name']} offset", 3),
                                  int(e["mano_index"])))
    by_name = {k.name: k for k in keypoints}
    tips = []
    for t in _strs(path, data, "fingertips"):
        if t not in by_name:
            raise HandSpecError(f"{path}: fingertip {t!r} is not the name of a keypoint")
        tips.append(by_name[t])
    mimic = []
    if "mimic" not in data:  # the model's own mimic tags (URDF), none for other formats
        try:
            info = read_model_info(model, str(fmt)) if fmt in ("mjcf", "urdf", "usd") else None
        except HandSpecError as e:
            raise HandSpecError(f"{path}: {e}") from None
        data["mimic"] = [{"joint": j, "driver": d, "multiplier": m, "offset": o} for j, d, m, o in (info.mimics if info else ())]
    for e in data["mimic"] if isinstance(data["mimic"], list) else [None]:
        e = _table(path, e, "mimic", ("joint", "driver", "multiplier"))
        mimic.append(MimicJoint(str(e["joint"]), str(e["driver"]), *_floats(path, [e["multiplier"], e.get("offset", 0.0)],
                                                                            f"mimic {e['joint']} multiplier/offset", 2)))
    wrist = data.get("wrist_joints")
    return HandSpec(
        name=str(data["name"]),
        model_path=model,
        model_format=str(fmt),
        side=str(data["side"]),
        root_body=str(data["root_body"]),
        wrist_joints=_strs(path, data, "wrist_joints") if wrist is not None else None,
        actuated_joints=_strs(path, data, "actuated_joints"),
        mimic_joints=tuple(mimic),
        wrist_gains=_floats(path, data["wrist_gains"], "wrist_gains", 4),
        finger_gains=_floats(path, data["finger_gains"], "finger_gains", 2),
        fingertips=tuple(tips),
        keypoints=tuple(keypoints),
        contact_bodies=_strs(path, data, "contact_bodies"),
        mano_wrist_to_root=_floats(path, data["mano_wrist_to_root"], "mano_wrist_to_root", 7),
        spec_path=path,
        finger_effort_limit=_effort(path, data.get("finger_effort_limit")),
        wrist_rest_quat=(_floats(path, data["wrist_rest_quat"], "wrist_rest_quat", 4)
                         if data.get("wrist_rest_quat") is not None else None),
    )


def _effort(path: Path, v: Any) -> float | None:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
        raise HandSpecError(f"{path}: finger_effort_limit must be a positive number [N m], got {v!r}")
    return float(v)


def load_hand_spec(path: str | Path) -> HandSpec:
    """Parse a spec file, read its model file, validate everything, and return the
    HandSpec with ``model_joints`` filled in model order. Raises HandSpecError."""
    spec = parse_hand_spec(path)
    spec.validate(check_model=False)
    try:
        info = read_model_info(spec.model_path, spec.model_format)
        wrist = set(spec.wrist_joints or ())
        spec = HandSpec(**{**spec.__dict__, "model_joints": tuple(j for j in info.movable_joints if j not in wrist)})
        spec.validate(check_model=True)
    except HandSpecError as e:
        # model-file errors name the model file; prefix the spec file that pointed at it
        if not str(e).startswith(str(spec.spec_path)):
            raise HandSpecError(f"{spec.spec_path}: {e}") from e
        raise
    return spec
