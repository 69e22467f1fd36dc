"""A stock-style URDF hand (no wrist joints, fingers up, <mimic> tags), written in the test
from our own Inspire MJCF: the spec loads with the URDF's mimic couplings, the sim adds the
wrist in the spec's rest frame, and the env builds and steps worlds on two objects."""

from __future__ import annotations

import re

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from dexplore.assets.hand_errors import HandSpecError
from dexplore.assets.hands import load_hand, spec_file_of
from dexplore.data.corpus import Corpus, load_corpus
from dexplore.env import DexploreEnv, EnvConfig
from dexplore.sim.builder import build_hand_builder
from dexplore.sim.config import SimConfig
from urdf_hands import urdf_from_mjcf

FINGERS_FORWARD = [0.0, 0.70710678, 0.0, 0.70710678]  # Ry(+90 deg), the built-in hands' rest frame
SIM = SimConfig(world_count=1, substeps=2, iterations=8, ls_iterations=4, randomize=False)


def _inspire_mimic() -> dict:
    spec = load_hand("inspire")
    return {m.joint: (m.driver, m.multiplier, m.offset) for m in spec.mimic_joints}


def _spec_text(model: str, *, rest=FINGERS_FORWARD, mimic_block: bool = False) -> str:
    """The bundled Inspire spec pointed at a URDF: no wrist joints, mimic left to the URDF."""
    text = (spec_file_of("inspire").parent / "spec.toml").read_text()
    text = text.replace('model = "inspire_right.xml"', f'model = "{model}"').replace('format = "mjcf"', 'format = "urdf"')
    text = re.sub(r"wrist_joints = \[[^\]]*\]\n", "" if rest is None else f"wrist_rest_quat = {rest}\n", text)
    if not mimic_block:
        text = re.sub(r"\[\[mimic\]\]\njoint = .*\ndriver = .*\nmultiplier = .*\noffset = .*\n", "", text)
    return text


@pytest.fixture(scope="module")
def urdf_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("urdf_hand")
    urdf_from_mjcf(spec_file_of("inspire").parent / "inspire_right.xml", d / "inspire.urdf", mimic=_inspire_mimic())
    (d / "spec.toml").write_text(_spec_text("inspire.urdf"))
    return d


def test_urdf_spec_reads_mimic_tags_and_rest_frame(urdf_dir):
    s, ref = load_hand(urdf_dir / "spec.toml"), load_hand("inspire")
    assert s.model_format == "urdf" and s.wrist_joints is None
    assert s.mimic_joints == ref.mimic_joints  # from the URDF's <mimic> tags, none in the spec
    assert s.finger_joints == ref.finger_joints and s.num_actions == ref.num_actions
    assert s.wrist_rest_quat == pytest.approx(FINGERS_FORWARD)


def test_added_wrist_rests_in_the_spec_frame(urdf_dir):
    """The added wrist's parent frame is the spec's rest frame: the same as the bundled MJCF's
    (palm down, fingers along world +x); without the field, the URDF's own (identity)."""
    cfg = SimConfig(world_count=1)
    urdf_hb = build_hand_builder(load_hand(urdf_dir / "spec.toml"), cfg)
    mjcf_hb = build_hand_builder(load_hand("inspire"), cfg)
    R = lambda hb: Rotation.from_quat(np.asarray(hb.joint_X_p[0], float)[3:]).as_matrix()
    assert np.allclose(R(urdf_hb), R(mjcf_hb), atol=1e-6)
    assert np.allclose(R(urdf_hb)[:, 2], [1, 0, 0], atol=1e-6)  # the palm's +z (fingers) along world +x
    assert urdf_hb.joint_dof_count == mjcf_hb.joint_dof_count == 18
    assert not any(j >= 0 for j in urdf_hb.joint_mimic_joint)  # mimic rides on the PD targets
    (urdf_dir / "plain.toml").write_text(_spec_text("inspire.urdf", rest=None))
    assert np.allclose(R(build_hand_builder(load_hand(urdf_dir / "plain.toml"), cfg)), np.eye(3), atol=1e-6)


def test_urdf_hand_env_steps_on_two_objects(urdf_dir):
    """World build (the old crash: 'floating' and 'base_joint' together) and env steps, on two
    objects; the keypoints match the bundled MJCF hand's in the same reset state."""
    c = load_corpus()
    corpus = Corpus(tuple(c.get(n) for n in ("box_000", "cylinder_000")))
    hands = {"urdf": load_hand(urdf_dir / "spec.toml"), "mjcf": load_hand("inspire")}
    envs = {k: DexploreEnv(h, corpus, EnvConfig(world_count=2, device="cpu", seed=0), SIM) for k, h in hands.items()}
    kp = {k: e.world.keypoints.numpy().copy() for k, e in envs.items()}
    assert len(set(envs["urdf"].world.object_index.tolist())) == 2
    assert np.abs(kp["urdf"] - kp["mjcf"]).max() < 1e-4
    env = envs["urdf"]
    for _ in range(3):
        obs, rew, done, extras = env.step(torch.zeros(2, env.num_actions))
    assert torch.isfinite(obs).all() and torch.isfinite(rew).all()
    assert extras["log"]["diverged_worlds"] == 0


@pytest.mark.parametrize("change,problem", [
    (lambda t: t.replace('driver = "index_proximal_joint"\nmultiplier = 1.06399', 'driver = "index_proximal_joint"\nmultiplier = 1.2'),
     r"mimic joint 'index_intermediate_joint': the spec has 'index_proximal_joint' x 1.2 \+ -0.04545, "
     r"model inspire\.urdf has 'index_proximal_joint' x 1.06399"),
    (lambda t: re.sub(r'\[\[mimic\]\]\njoint = "pinky_intermediate_joint"\n.*\n.*\n.*\n', "", t).replace(
        '"pinky_proximal_joint"]', '"pinky_proximal_joint", "pinky_intermediate_joint"]'),
     r"joint 'pinky_intermediate_joint' is a mimic of 'pinky_proximal_joint' in model inspire\.urdf"),
    (lambda t: t.replace(f"wrist_rest_quat = {FINGERS_FORWARD}", "wrist_rest_quat = [0, 0, 0, 2]"),
     r"wrist_rest_quat \(0\.0, 0\.0, 0\.0, 2\.0\) is not a unit quaternion"),
    (lambda t: t.replace(f"wrist_rest_quat = {FINGERS_FORWARD}", "wrist_rest_quat = [0, 1]"),
     r"'wrist_rest_quat' must be a list of 4 numbers"),
])
def test_bad_mimic_or_rest_frame_is_one_line_naming_the_spec(urdf_dir, change, problem):
    path = urdf_dir / "bad.toml"
    text = _spec_text("inspire.urdf", mimic_block=True)  # the spec's mimic block, checked against the URDF's
    assert change(text) != text
    path.write_text(change(text))
    with pytest.raises(HandSpecError, match=problem) as e:
        load_hand(path)
    assert str(e.value).startswith(str(path.resolve())) and "\n" not in str(e.value)


def test_rest_frame_with_wrist_joints_is_refused(tmp_path):
    text = (spec_file_of("inspire").parent / "spec.toml").read_text()
    model = spec_file_of("inspire").parent / "inspire_right.xml"
    (tmp_path / "s.toml").write_text(text.replace('model = "inspire_right.xml"', f'model = "{model}"')
                                     + "")
    lines = (tmp_path / "s.toml").read_text().splitlines()
    lines.insert(1, f"wrist_rest_quat = {FINGERS_FORWARD}")
    (tmp_path / "s.toml").write_text("\n".join(lines) + "\n")
    with pytest.raises(HandSpecError, match=r"wrist_rest_quat is only for specs without wrist_joints"):
        load_hand(tmp_path / "s.toml")


def test_missing_collision_mesh_is_an_error_naming_the_file(tmp_path):
    urdf_from_mjcf(spec_file_of("inspire").parent / "inspire_right.xml", tmp_path / "inspire.urdf",
                   mimic=_inspire_mimic(), collision_mesh="meshes/palm_collision.obj")
    (tmp_path / "spec.toml").write_text(_spec_text("inspire.urdf"))
    with pytest.raises(HandSpecError, match=r"spec\.toml: .*inspire\.urdf: link 'palm': collision mesh file "
                                            r"'meshes/palm_collision\.obj' not found"):
        load_hand(tmp_path / "spec.toml")


def test_dexplore_train_runs_on_the_urdf_spec(urdf_dir, tmp_path):
    """The route a user takes: `dexplore-train --hand <spec.toml>` trains an iteration and writes
    its checkpoint (it crashed in the sim build before the wrist was added)."""
    from conftest import TINY_TRAIN

    from dexplore.cli import train as train_cli

    run = tmp_path / "run"
    assert train_cli.main(TINY_TRAIN + ["--hand", str(urdf_dir / "spec.toml"), "--iterations", "1", "--no-evaluate",
                                        "--run-dir", str(run)]) == 0
    assert list(run.rglob("*.pt"))


def test_many_shape_hand_on_two_objects(tmp_path):
    """A hand with more collision shapes than ours (every box cut into 4 slabs: 44 shapes instead
    of 20, as many as a vendor's hand) builds on two objects (MuJoCo's collision-mask compiler used to give up)
    and steps; the compiled masks still give hand-object and hand-table contacts and no
    hand-hand ones (the hand's one negative collision group)."""
    urdf_from_mjcf(spec_file_of("inspire").parent / "inspire_right.xml", tmp_path / "inspire.urdf",
                   mimic=_inspire_mimic(), split=4)
    (tmp_path / "spec.toml").write_text(_spec_text("inspire.urdf"))
    c = load_corpus()
    corpus = Corpus(tuple(c.get(n) for n in ("box_000", "cylinder_000")))
    env = DexploreEnv(load_hand(tmp_path / "spec.toml"), corpus, EnvConfig(world_count=2, device="cpu"), SIM)
    world = env.world
    body = world.model.shape_body.numpy()
    hand_shapes = (body >= 0) & (body % world.layout.bodies_per_world < world.layout.object_body)
    assert hand_shapes.sum() == 2 * 44  # per world: 32 palm slabs + 12 finger capsules
    for _ in range(2):
        obs, *_ = env.step(torch.zeros(2, env.num_actions))
    assert torch.isfinite(obs).all()
    mj = world.solver.mj_model
    geom_shape = world.solver.mjc_geom_to_newton_shape.numpy()[0]
    labels = world.model.shape_label
    role = np.array(["hand" if hand_shapes[s] else labels[s].split("_")[0] for s in geom_shape])
    ct, ca = mj.geom_contype.astype(np.int64), mj.geom_conaffinity.astype(np.int64)
    touch = ((ct[:, None] & ca[None, :]) | (ct[None, :] & ca[:, None])) != 0
    h, o, t = role == "hand", role == "object", role == "table"
    assert h.sum() == 44 and o.any() and t.any()
    assert not touch[np.ix_(h, h)].any()
    assert touch[np.ix_(h, o)].all() and touch[np.ix_(h, t)].all() and touch[np.ix_(o, t)].all()


def test_vendor_allegro_urdf_steps_on_two_objects(tmp_path, reference_assets):
    """The dex-urdf Allegro URDF as published (no wrist joints, fingers up, mesh fingertip
    colliders), with the rest frame turned fingers forward: builds on two objects and steps."""
    model = reference_assets / "allegro_hand/dex-urdf/robots/hands/allegro_hand/allegro_hand_right.urdf"
    tips = {"thumb": ("link_15.0_tip", 4), "index": ("link_3.0_tip", 8), "middle": ("link_7.0_tip", 12),
            "ring": ("link_11.0_tip", 16)}
    ours = load_hand("allegro")
    spec = {"name": "allegro_official", "model": str(model), "side": "right", "root_body": "base_link",
            "actuated_joints": list(ours.actuated_joints), "wrist_gains": list(ours.wrist_gains),
            "finger_gains": list(ours.finger_gains), "finger_effort_limit": ours.finger_effort_limit,
            "wrist_rest_quat": FINGERS_FORWARD, "fingertips": [f"{f}_tip" for f in tips],
            "keypoints": [{"name": "wrist", "body": "wrist", "offset": [0, 0, 0], "mano_index": 0}]
            + [{"name": f"{f}_tip", "body": b, "offset": [0, 0, 0], "mano_index": i} for f, (b, i) in tips.items()],
            "contact_bodies": ["base_link"] + [f"link_{i}.0" for i in range(16)],
            "mano_wrist_to_root": list(ours.mano_wrist_to_root)}
    import yaml

    (tmp_path / "allegro.yaml").write_text(yaml.safe_dump(spec))
    c = load_corpus()
    env = DexploreEnv(load_hand(tmp_path / "allegro.yaml"), Corpus(tuple(c.get(n) for n in ("box_000", "cylinder_000"))),
                      EnvConfig(world_count=2, device="cpu"), SIM)
    for _ in range(3):
        obs, rew, done, extras = env.step(torch.zeros(2, env.num_actions))
    assert torch.isfinite(obs).all() and extras["log"]["diverged_worlds"] == 0
