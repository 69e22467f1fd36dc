"""USD export of a rollout: prims, time samples, pose round trip, bad files."""

from __future__ import annotations

import numpy as np
import pytest
from test_rollout import toy_rollout

from dexplore.viewer import RolloutError
from dexplore.viewer.usd_export import load_rollout_usd, save_rollout_usd


def test_usd_prims_and_time_samples(tmp_path):
    from pxr import Usd, UsdGeom

    r = toy_rollout(T=15, fps=30.0)
    path = save_rollout_usd(r, tmp_path / "r.usda")
    stage = Usd.Stage.Open(str(path))
    assert stage.GetTimeCodesPerSecond() == 30.0
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, 14.0)
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    for p in ["/Rollout/Hand/" + n for n in r.body_names] + [
            "/Rollout/Hand/palm/geom", "/Rollout/Object/geom", "/Rollout/Reference/Keypoints",
            "/Rollout/Reference/Skeleton", "/Rollout/Reference/GhostObject/geom"]:
        assert stage.GetPrimAtPath(p).IsValid(), p
    ghost = UsdGeom.Mesh(stage.GetPrimAtPath("/Rollout/Reference/GhostObject/geom"))
    assert list(ghost.GetDisplayOpacityAttr().Get()) == pytest.approx([0.35])
    op = UsdGeom.Xformable(stage.GetPrimAtPath("/Rollout/Hand/f0_dist")).GetOrderedXformOps()[0]
    assert op.GetTimeSamples() == list(map(float, range(15)))
    # the translate at t = 9 is the body's position at frame 9
    np.testing.assert_allclose(op.Get(9), r.body_pose[9, 2, :3], atol=1e-6)
    skel = UsdGeom.BasisCurves(stage.GetPrimAtPath("/Rollout/Reference/Skeleton"))
    pts = np.asarray(skel.GetPointsAttr().Get(4))
    assert pts.shape == (40, 3)                        # 20 bones x 2 ends
    np.testing.assert_allclose(pts[0], r.ref_keypoints[4, 1], atol=1e-6)   # bone 1 -> 0
    np.testing.assert_allclose(pts[1], r.ref_keypoints[4, 0], atol=1e-6)


def test_usd_round_trip(tmp_path):
    r = toy_rollout(T=10)
    back = load_rollout_usd(save_rollout_usd(r, tmp_path / "r.usdc"))
    assert back.body_names == r.body_names and back.fps == r.fps
    assert (back.sequence_name, back.object_name) == (r.sequence_name, r.object_name)
    for name in ("body_pose", "object_pose", "ref_object_pose", "ref_keypoints", "reward_terms",
                 "scope_envelopes"):
        np.testing.assert_allclose(getattr(back, name), getattr(r, name), atol=1e-6, err_msg=name)
    np.testing.assert_array_equal(back.contacts, r.contacts)
    np.testing.assert_allclose(back.geometry.object_mesh[0], r.geometry.object_mesh[0])
    np.testing.assert_array_equal(back.geometry.body_meshes[3][1], r.geometry.body_meshes[3][1])


def test_usd_bad_files(tmp_path):
    import dataclasses

    with pytest.raises(RolloutError, match="nope.usda: no such file"):
        load_rollout_usd(tmp_path / "nope.usda")
    from pxr import Usd

    stage = Usd.Stage.CreateNew(str(tmp_path / "empty.usda"))
    stage.GetRootLayer().Save()
    with pytest.raises(RolloutError, match="empty.usda: not a rollout USD file"):
        load_rollout_usd(tmp_path / "empty.usda")
    with pytest.raises(RolloutError, match="bare.usda: the rollout has no geometry"):
        save_rollout_usd(dataclasses.replace(toy_rollout(T=2), geometry=None), tmp_path / "bare.usda")
