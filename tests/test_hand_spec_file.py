"""Bring-your-own hands: spec files for URDF / MJCF / USD, and every malformed input
failing at load with the file and the problem in the message."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
import yaml

from dexplore.assets.hand_errors import HandSpecError
from dexplore.assets.hands import load_hand, spec_file_of

INSPIRE_URDF = "inspire_hand/dex-urdf/robots/hands/inspire_hand/inspire_hand_right.urdf"
ALLEGRO_URDF = "allegro_hand/dex-urdf/robots/hands/allegro_hand/allegro_hand_right.urdf"
INSPIRE_FINGERS = ["index", "middle", "ring", "pinky"]


def inspire_urdf_spec(model: str) -> dict:
    """Spec for the official dex-urdf Inspire URDF (root `base`, no wrist joints)."""
    tips = {"thumb": 4, "index": 8, "middle": 12, "ring": 16, "pinky": 20}
    return {
        "name": "inspire_official",
        "model": model,
        "side": "right",
        "root_body": "base",
        "actuated_joints": ["thumb_proximal_yaw_joint", "thumb_proximal_pitch_joint"]
        + [f"{f}_proximal_joint" for f in INSPIRE_FINGERS],
        "mimic": [{"joint": "thumb_intermediate_joint", "driver": "thumb_proximal_pitch_joint", "multiplier": 1.334},
                  {"joint": "thumb_distal_joint", "driver": "thumb_proximal_pitch_joint", "multiplier": 0.667}]
        + [{"joint": f"{f}_intermediate_joint", "driver": f"{f}_proximal_joint", "multiplier": 1.06399, "offset": -0.04545}
           for f in INSPIRE_FINGERS],
        "wrist_gains": [1000.0, 30.0, 20.0, 1.0],
        "finger_gains": [100.0, 10.0],
        "fingertips": [f"{f}_tip" for f in tips],
        "keypoints": [{"name": "wrist", "body": "base", "offset": [0.0, 0.0, 0.0], "mano_index": 0}]
        + [{"name": f"{f}_tip", "body": f"{f}_tip", "offset": [0.0, 0.0, 0.0], "mano_index": i} for f, i in tips.items()],
        "contact_bodies": ["hand_base_link", "thumb_proximal", "index_proximal", "index_intermediate"],
        "mano_wrist_to_root": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
    }


def _toml_value(v) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def write_toml(path: Path, spec: dict) -> Path:
    """Minimal TOML writer (scalars, lists, arrays of tables) for the test specs."""
    lines, tables = [], []
    for k, v in spec.items():
        if isinstance(v, list) and v and isinstance(v[0], dict):
            tables.append((k, v))
        else:
            lines.append(f"{k} = {_toml_value(v)}")
    for k, rows in tables:
        for row in rows:
            lines.append(f"\n[[{k}]]")
            lines += [f"{kk} = {_toml_value(vv)}" for kk, vv in row.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def inspire_spec(tmp_path, reference_assets):
    """(spec dict with a model path relative to the spec dir, spec path)."""
    model = os.path.relpath(reference_assets / INSPIRE_URDF, tmp_path)
    return inspire_urdf_spec(model), tmp_path / "hand.toml"


def test_byo_official_inspire_urdf(inspire_spec):
    spec, path = inspire_spec
    s = load_hand(write_toml(path, spec))
    assert s.model_format == "urdf" and s.wrist_joints is None and s.spec_path == path.resolve()
    assert (s.num_finger_dofs, s.num_actuated, s.num_mimic, s.num_actions) == (12, 6, 6, 12)
    assert s.finger_joints[0] == "thumb_proximal_yaw_joint"  # URDF file order


def test_byo_official_allegro_urdf_yaml(tmp_path, reference_assets):
    model = os.path.relpath(reference_assets / ALLEGRO_URDF, tmp_path)
    tips = {"thumb": ("link_15.0_tip", 4), "index": ("link_3.0_tip", 8), "middle": ("link_7.0_tip", 12),
            "ring": ("link_11.0_tip", 16)}
    spec = {
        "name": "allegro_official", "model": model, "side": "right", "root_body": "base_link",
        "actuated_joints": [f"joint_{i}.0" for i in range(16)], "mimic": [],
        "wrist_gains": [2000.0, 90.0, 40.0, 2.0], "finger_gains": [100.0, 10.0],
        "fingertips": [f"{f}_tip" for f in tips],
        "keypoints": [{"name": "wrist", "body": "wrist", "offset": [0, 0, 0], "mano_index": 0}]
        + [{"name": f"{f}_tip", "body": b, "offset": [0, 0, 0], "mano_index": i} for f, (b, i) in tips.items()],
        "contact_bodies": ["base_link"] + [f"link_{i}.0" for i in range(16)],
        "mano_wrist_to_root": [0, 0, 0, 0, 0, 0, 1],
    }
    path = tmp_path / "allegro.yaml"
    path.write_text(yaml.safe_dump(spec))
    s = load_hand(path)
    assert (s.num_finger_dofs, s.num_actuated, s.num_mimic, s.num_actions) == (16, 16, 0, 22)


def test_byo_mjcf_copy_of_builtin(tmp_path):
    """A user MJCF: the bundled Inspire files copied elsewhere, loaded by path."""
    src = spec_file_of("inspire").parent
    shutil.copy(src / "inspire_right.xml", tmp_path / "inspire_right.xml")
    text = (src / "spec.toml").read_text().replace('name = "inspire"', 'name = "mine"')
    (tmp_path / "spec.toml").write_text(text)
    s = load_hand(tmp_path / "spec.toml")
    assert s.name == "mine" and s.model_path == (tmp_path / "inspire_right.xml").resolve() and s.num_mimic == 6


def _usd_hand(path: Path) -> None:
    from pxr import Gf, Usd, UsdGeom, UsdPhysics

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.Xform.Define(stage, "/hand")
    for name in ("palm", "finger"):
        prim = UsdGeom.Xform.Define(stage, f"/hand/{name}").GetPrim()
        UsdPhysics.RigidBodyAPI.Apply(prim)
        UsdPhysics.MassAPI.Apply(prim).CreateMassAttr(0.1)
    j = UsdPhysics.RevoluteJoint.Define(stage, "/hand/finger_joint")
    j.CreateBody0Rel().SetTargets(["/hand/palm"])
    j.CreateBody1Rel().SetTargets(["/hand/finger"])
    j.CreateAxisAttr("Y")
    j.CreateLocalPos0Attr(Gf.Vec3f(0, 0, 0.05))
    stage.GetRootLayer().Save()


def _usd_spec(model: str, joint: str = "finger_joint") -> dict:
    return {"name": "usdhand", "model": model, "side": "left", "root_body": "palm", "actuated_joints": [joint],
            "mimic": [], "wrist_gains": [1.0, 1.0, 1.0, 1.0], "finger_gains": [100.0, 10.0],
            "fingertips": ["tip"], "contact_bodies": ["palm", "finger"],
            "keypoints": [{"name": "wrist", "body": "palm", "offset": [0, 0, 0], "mano_index": 0},
                          {"name": "tip", "body": "finger", "offset": [0, 0, 0.03], "mano_index": 8}],
            "mano_wrist_to_root": [0, 0, 0, 0, 0, 0, 1]}


def test_byo_usd(tmp_path):
    _usd_hand(tmp_path / "hand.usda")
    s = load_hand(write_toml(tmp_path / "usd.toml", _usd_spec("hand.usda")))
    assert s.model_format == "usd" and s.finger_joints == ("finger_joint",) and s.side == "left"
    with pytest.raises(HandSpecError, match=r"usd2\.toml.*'nope' is not in model hand\.usda"):
        load_hand(write_toml(tmp_path / "usd2.toml", _usd_spec("hand.usda", joint="nope")))


# ------------------------------------------------------------------ malformed inputs
def _mutate(spec: dict, case: str) -> dict:
    s = {k: (list(v) if isinstance(v, list) else v) for k, v in spec.items()}
    if case == "missing_field":
        del s["contact_bodies"]
    elif case == "missing_joint":
        s["actuated_joints"][0] = "thumb_proximal_yaw_jiont"
    elif case == "bad_mimic_target":
        s["mimic"][2] = {**s["mimic"][2], "driver": "index_intermediate_joint"}
    elif case == "mimic_unknown_joint":
        s["mimic"][0] = {**s["mimic"][0], "joint": "thumb_phantom_joint"}
    elif case == "unknown_keypoint_body":
        s["keypoints"][1] = {**s["keypoints"][1], "body": "thumb_tipp"}
    elif case == "unknown_root_body":
        s["root_body"] = "palm_link"
    elif case == "unknown_contact_body":
        s["contact_bodies"].append("wrist_camera")
    elif case == "uncovered_joint":
        s["mimic"] = s["mimic"][:-1]
    elif case == "no_wrist_keypoint":
        s["keypoints"] = s["keypoints"][1:]
    elif case == "bad_quat":
        s["mano_wrist_to_root"] = [0, 0, 0, 0, 0, 0, 2.0]
    elif case == "bad_side":
        s["side"] = "middle"
    elif case == "wrong_gain_count":
        s["finger_gains"] = [100.0]
    elif case == "unknown_fingertip":
        s["fingertips"].append("sixth_tip")
    elif case == "model_not_found":
        s["model"] = "nowhere/hand.urdf"
    return s


@pytest.mark.parametrize("case,problem", [
    ("missing_field", r"missing required field\(s\) \['contact_bodies'\]"),
    ("missing_joint", r"joint 'thumb_proximal_yaw_jiont' is not in model"),
    ("bad_mimic_target", r"driver 'index_intermediate_joint' is not an actuated joint"),
    ("mimic_unknown_joint", r"joint 'thumb_phantom_joint' is not in model"),
    ("unknown_keypoint_body", r"body 'thumb_tipp' is not in model"),
    ("unknown_root_body", r"root_body 'palm_link' is not a body"),
    ("unknown_contact_body", r"contact body 'wrist_camera' is not in model"),
    ("uncovered_joint", r"\['pinky_intermediate_joint'\] .* neither wrist, actuated nor mimic"),
    ("no_wrist_keypoint", r"must include the wrist"),
    ("bad_quat", r"quaternion is not unit length"),
    ("bad_side", r"side must be 'right' or 'left'"),
    ("wrong_gain_count", r"'finger_gains' must be a list of 2 numbers"),
    ("unknown_fingertip", r"fingertip 'sixth_tip' is not the name of a keypoint"),
    ("model_not_found", r"hand\.urdf: model file not found"),
])
def test_bad_spec_fails_naming_file(inspire_spec, case, problem):
    spec, path = inspire_spec
    path = write_toml(path, _mutate(spec, case))
    with pytest.raises(HandSpecError, match=problem) as e:
        load_hand(path)
    assert str(e.value).startswith(str(path.resolve())), str(e.value)


def test_unreadable_model_xml(tmp_path, reference_assets):
    (tmp_path / "broken.urdf").write_text("<robot name='x'><link name='a'></robot>")
    path = write_toml(tmp_path / "hand.toml", inspire_urdf_spec("broken.urdf"))
    with pytest.raises(HandSpecError, match=r"hand\.toml: .*broken\.urdf: unreadable XML"):
        load_hand(path)


def test_unreadable_spec_file(tmp_path):
    path = tmp_path / "hand.toml"
    path.write_text('name = "x"\nmodel = \n')
    with pytest.raises(HandSpecError, match=r"hand\.toml: unreadable spec file"):
        load_hand(path)
    with pytest.raises(HandSpecError, match=r"missing\.toml: cannot read spec file"):
        load_hand(tmp_path / "missing.toml")


def test_unknown_hand_name():
    with pytest.raises(HandSpecError, match=r"unknown hand 'shadow'"):
        load_hand("shadow")


def test_mjcf_wrist_joint_types_checked(tmp_path):
    """wrist_joints naming finger hinges instead of 3 slides + 3 hinges is rejected."""
    src = spec_file_of("allegro").parent
    shutil.copy(src / "allegro_right.xml", tmp_path / "allegro_right.xml")
    text = (src / "spec.toml").read_text()
    text = text.replace('wrist_joints = ["wrist_x", "wrist_y", "wrist_z"',
                        'wrist_joints = ["wrist_rx", "wrist_y", "wrist_z"')
    text = text.replace('"wrist_rx", "wrist_ry", "wrist_rz"]', '"wrist_x", "wrist_ry", "wrist_rz"]')
    (tmp_path / "spec.toml").write_text(text)
    with pytest.raises(HandSpecError, match=r"spec\.toml: wrist_joints must be 3 slide then 3 hinge"):
        load_hand(tmp_path / "spec.toml")


@pytest.mark.parametrize("case", ["missing_field", "mujoco_rejects_model"])
def test_dexplore_info_reports_a_bad_spec_in_one_line(tmp_path, capsys, case):
    """dexplore-info, like dexplore-train: one line naming the spec file, exit status 2 (no traceback)."""
    from dexplore.cli import info as info_cli

    src = spec_file_of("inspire").parent
    text = (src / "spec.toml").read_text()
    xml = (src / "inspire_right.xml").read_text()
    if case == "missing_field":
        text = text.replace('side = "right"\n', "")
    else:  # our reader accepts it, MuJoCo's compiler (hand mass) does not: a box with a negative size
        xml = xml.replace('size="0.0248 0.0248 0.0139"', 'size="-0.0248 0.0248 0.0139"', 1)
    (tmp_path / "inspire_right.xml").write_text(xml)
    (tmp_path / "spec.toml").write_text(text)
    assert info_cli.main(["--hands", str(tmp_path / "spec.toml")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"dexplore-info: error: {(tmp_path / 'spec.toml').resolve()}: ")
    assert ("missing required field" if case == "missing_field" else "MuJoCo cannot compile inspire_right.xml") in err
