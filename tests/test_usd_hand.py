"""A USD hand without wrist joints, written in the test with usd-core (a palm and one finger,
box colliders, an articulation root): the sim adds the 6-DoF wrist and the env builds and steps
worlds on two objects; without an articulation root the build fails in one line saying what to add."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dexplore.assets.hands import load_hand
from dexplore.data.corpus import Corpus, load_corpus
from dexplore.env import DexploreEnv, EnvConfig
from dexplore.sim.builder import SimBuildError, build_hand_builder
from dexplore.sim.config import SimConfig
from test_hand_spec_file import _usd_spec, write_toml

SIM = SimConfig(world_count=1, substeps=2, iterations=8, ls_iterations=4, randomize=False)
FINGERS_FORWARD = [0.0, 0.70710678, 0.0, 0.70710678]


def usd_hand(path, articulation_root: bool = True):
    """A two-body USD hand: palm at the origin, a finger 6 cm up on a hinge about y (0-90 deg)."""
    from pxr import Gf, Usd, UsdGeom, UsdPhysics

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    root = UsdGeom.Xform.Define(stage, "/hand").GetPrim()
    if articulation_root:
        UsdPhysics.ArticulationRootAPI.Apply(root)
    for name, z in (("palm", 0.0), ("finger", 0.06)):
        body = UsdGeom.Xform.Define(stage, f"/hand/{name}")
        body.AddTranslateOp().Set(Gf.Vec3d(0, 0, z))
        UsdPhysics.RigidBodyAPI.Apply(body.GetPrim())
        UsdPhysics.MassAPI.Apply(body.GetPrim()).CreateMassAttr(0.1)
        box = UsdGeom.Cube.Define(stage, f"/hand/{name}/collider")
        box.CreateSizeAttr(0.02)
        UsdPhysics.CollisionAPI.Apply(box.GetPrim())
    joint = UsdPhysics.RevoluteJoint.Define(stage, "/hand/finger_joint")
    joint.CreateBody0Rel().SetTargets(["/hand/palm"])
    joint.CreateBody1Rel().SetTargets(["/hand/finger"])
    joint.CreateAxisAttr("Y")
    joint.CreateLocalPos0Attr(Gf.Vec3f(0, 0, 0.06))
    joint.CreateLowerLimitAttr(0.0)
    joint.CreateUpperLimitAttr(90.0)
    stage.GetRootLayer().Save()


def _spec(tmp_path, model: str):
    spec = dict(_usd_spec(model), side="right", wrist_rest_quat=FINGERS_FORWARD)
    return load_hand(write_toml(tmp_path / f"{model}.toml", spec))


def test_usd_hand_without_wrist_joints_builds_and_steps(tmp_path):
    usd_hand(tmp_path / "hand.usda")
    hand = _spec(tmp_path, "hand.usda")
    assert hand.wrist_joints is None
    hb = build_hand_builder(hand, SIM)
    assert hb.joint_count == 2 and hb.joint_dof_count == 7  # the added 6-DoF wrist, then the finger
    assert hb.joint_parent[0] == -1 and sum(hb.joint_dof_dim[0]) == 6
    np.testing.assert_allclose(np.asarray(hb.joint_X_p[0], float)[3:], FINGERS_FORWARD, atol=1e-6)
    c = load_corpus()
    env = DexploreEnv(hand, Corpus(tuple(c.get(n) for n in ("box_000", "cylinder_000"))),
                      EnvConfig(world_count=2, device="cpu", seed=0), SIM)
    assert len(set(env.world.object_index.tolist())) == 2
    for _ in range(3):
        obs, rew, done, extras = env.step(torch.zeros(2, env.num_actions))
    assert torch.isfinite(obs).all() and torch.isfinite(rew).all()
    assert extras["log"]["diverged_worlds"] == 0


def test_usd_hand_without_articulation_root_is_one_line(tmp_path):
    usd_hand(tmp_path / "loose.usda", articulation_root=False)
    with pytest.raises(SimBuildError, match=r"loose\.usda: the hand's root body has no joint to the world, so the wrist "
                                            r"cannot be added; apply UsdPhysics\.ArticulationRootAPI") as e:
        build_hand_builder(_spec(tmp_path, "loose.usda"), SIM)
    assert "\n" not in str(e.value)
