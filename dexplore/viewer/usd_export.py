"""USD export of a :class:`Rollout` (usd-core, ``pxr``) and its reload.

Stage layout (z up, metres, ``timeCodesPerSecond`` = fps, time codes 0 .. T-1)::

    /Rollout                         Xform, default prim; customData: sequence, hand, object, fps
      Hand/<body>                    Xform, time-sampled translate + orient (quat) ops
        geom                         Mesh, the body's collision geometry (body frame)
      Object, Object/geom            the simulated object
      Reference/Keypoints            Points, 21 MANO keypoints, time-sampled positions
      Reference/Skeleton             BasisCurves (linear), 20 bones, time-sampled points
      Reference/GhostObject(/geom)   the reference object, displayOpacity 0.35
    attributes on /Rollout: dexplore:contacts (bool[] per frame), dexplore:rewardTerms,
    dexplore:scopeEnvelopes (float[] per frame), with their names as customData.

Newton's ``ViewerUSD`` writes a Model/State with Newton's own prim names and no reference;
the rollout is host data with our names and a ghost, so it is written here with ``pxr``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dexplore.viewer.errors import RolloutError
from dexplore.viewer.rollout import Rollout
from dexplore.viewer.scene import MANO_PARENTS

__all__ = ["load_rollout_usd", "save_rollout_usd"]

ROOT = "/Rollout"


def _ident(name: str) -> str:
    from pxr import Tf

    return Tf.MakeValidIdentifier(name)


def _posed_mesh(stage, path: str, mesh, pose: np.ndarray, opacity: float | None, color):
    from pxr import Gf, UsdGeom, Vt

    xf = UsdGeom.Xform.Define(stage, path)
    tr, orient = xf.AddTranslateOp(), xf.AddOrientOp()
    for t, p in enumerate(pose):
        tr.Set(Gf.Vec3d(*map(float, p[:3])), t)
        orient.Set(Gf.Quatf(float(p[6]), float(p[3]), float(p[4]), float(p[5])), t)
    v, f = mesh
    if len(f):
        m = UsdGeom.Mesh.Define(stage, path + "/geom")
        m.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(v, np.float32)))
        m.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(f)))
        m.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.ascontiguousarray(f.reshape(-1), np.int32)))
        m.CreateDisplayColorAttr([Gf.Vec3f(*[c / 255.0 for c in color])])
        if opacity is not None:
            m.CreateDisplayOpacityAttr([float(opacity)])
    return xf


def save_rollout_usd(rollout: Rollout, path: str | Path) -> Path:
    """Write ``rollout`` (needs ``geometry``) to a ``.usd``/``.usda``/``.usdc`` file."""
    from pxr import Gf, Sdf, Usd, UsdGeom, Vt

    from dexplore.viewer.scene import GHOST_COLOR, HAND_COLOR, OBJECT_COLOR

    path = Path(path)
    r = rollout.validate(str(path))
    if r.geometry is None:
        raise RolloutError(f"{path}: the rollout has no geometry to export")
    path.parent.mkdir(parents=True, exist_ok=True)
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(r.fps)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(r.frame_count - 1)
    root = UsdGeom.Xform.Define(stage, ROOT)
    stage.SetDefaultPrim(root.GetPrim())
    root.GetPrim().SetCustomData({"sequence": r.sequence_name, "hand": r.hand_name,
                                  "object": r.object_name, "fps": r.fps, "world": r.world_index})
    UsdGeom.Scope.Define(stage, ROOT + "/Hand")
    for i, name in enumerate(r.body_names):
        xf = _posed_mesh(stage, f"{ROOT}/Hand/{_ident(name)}", r.geometry.body_meshes[i],
                         r.body_pose[:, i], None, HAND_COLOR)
        xf.GetPrim().SetCustomDataByKey("dexplore:name", name)
        xf.GetPrim().SetCustomDataByKey("dexplore:index", i)
    _posed_mesh(stage, ROOT + "/Object", r.geometry.object_mesh, r.object_pose, None, OBJECT_COLOR)
    UsdGeom.Scope.Define(stage, ROOT + "/Reference")
    _posed_mesh(stage, ROOT + "/Reference/GhostObject", r.geometry.object_mesh, r.ref_object_pose,
                0.35, GHOST_COLOR)
    kp_prim = UsdGeom.Points.Define(stage, ROOT + "/Reference/Keypoints")
    kp_prim.CreateWidthsAttr(Vt.FloatArray([0.008] * 21))
    skel = UsdGeom.BasisCurves.Define(stage, ROOT + "/Reference/Skeleton")
    skel.CreateTypeAttr(UsdGeom.Tokens.linear)
    skel.CreateCurveVertexCountsAttr(Vt.IntArray([2] * 20))
    skel.CreateWidthsAttr(Vt.FloatArray([0.003]))
    skel.CreateDisplayColorAttr([Gf.Vec3f(*[c / 255.0 for c in GHOST_COLOR])])
    bone_idx = np.stack([np.arange(1, 21), np.array(MANO_PARENTS[1:])], axis=1).reshape(-1)
    kp_attr, sk_attr = kp_prim.CreatePointsAttr(), skel.CreatePointsAttr()
    prim = root.GetPrim()
    attrs = {}
    for key, names, typ in (("contacts", r.body_names, Sdf.ValueTypeNames.BoolArray),
                            ("rewardTerms", r.reward_names, Sdf.ValueTypeNames.FloatArray),
                            ("scopeEnvelopes", r.scope_names, Sdf.ValueTypeNames.FloatArray)):
        a = prim.CreateAttribute(f"dexplore:{key}", typ)
        a.SetCustomDataByKey("names", Vt.StringArray(list(names)))
        attrs[key] = a
    for t in range(r.frame_count):
        kp = r.ref_keypoints[t]
        kp_attr.Set(Vt.Vec3fArray.FromNumpy(kp), t)
        sk_attr.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(kp[bone_idx])), t)
        attrs["contacts"].Set(Vt.BoolArray([bool(c) for c in r.contacts[t]]), t)
        attrs["rewardTerms"].Set(Vt.FloatArray.FromNumpy(r.reward_terms[t]), t)
        attrs["scopeEnvelopes"].Set(Vt.FloatArray.FromNumpy(r.scope_envelopes[t]), t)
    stage.GetRootLayer().Save()
    return path


def _read_pose(prim, T: int, where: str) -> np.ndarray:
    from pxr import UsdGeom

    ops = {op.GetOpType(): op for op in UsdGeom.Xformable(prim).GetOrderedXformOps()}
    tr, orient = ops.get(UsdGeom.XformOp.TypeTranslate), ops.get(UsdGeom.XformOp.TypeOrient)
    if tr is None or orient is None:
        raise RolloutError(f"{where}: {prim.GetPath()} has no translate/orient ops")
    out = np.zeros((T, 7), np.float32)
    for t in range(T):
        q = orient.Get(t)
        out[t, :3] = tr.Get(t)
        out[t, 3:6], out[t, 6] = q.GetImaginary(), q.GetReal()
    return out


def load_rollout_usd(path: str | Path) -> Rollout:
    """Read a file written by :func:`save_rollout_usd` back into a :class:`Rollout` (poses
    and per-frame arrays from the time samples, meshes from the ``geom`` prims; ``joint_q``
    is not exported and comes back with J = 0)."""
    from pxr import Usd

    from dexplore.viewer.geometry import SceneGeometry

    path = Path(path)
    if not path.is_file():
        raise RolloutError(f"{path}: no such file")
    stage = Usd.Stage.Open(str(path))
    root = stage.GetPrimAtPath(ROOT) if stage else None
    if not root:
        raise RolloutError(f"{path}: not a rollout USD file (no {ROOT} prim)")
    info = root.GetCustomData()
    T = int(stage.GetEndTimeCode()) + 1

    def mesh_of(prim):
        g = prim.GetChild("geom")
        if not g:
            return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32)
        return (np.asarray(g.GetAttribute("points").Get(), np.float32),
                np.asarray(g.GetAttribute("faceVertexIndices").Get(), np.int32).reshape(-1, 3))

    bodies = sorted(stage.GetPrimAtPath(ROOT + "/Hand").GetChildren(),
                    key=lambda p: p.GetCustomDataByKey("dexplore:index"))
    names = tuple(str(p.GetCustomDataByKey("dexplore:name")) for p in bodies)
    body_pose = np.stack([_read_pose(p, T, str(path)) for p in bodies], axis=1) if bodies \
        else np.zeros((T, 0, 7), np.float32)
    obj = stage.GetPrimAtPath(ROOT + "/Object")
    ghost = stage.GetPrimAtPath(ROOT + "/Reference/GhostObject")
    kp_attr = stage.GetPrimAtPath(ROOT + "/Reference/Keypoints").GetAttribute("points")
    per_frame = {k: root.GetAttribute(f"dexplore:{k}") for k in ("contacts", "rewardTerms", "scopeEnvelopes")}

    def series(key, dtype, width):
        return np.array([np.asarray(per_frame[key].Get(t), dtype) for t in range(T)]).reshape(T, width)

    reward_names = tuple(per_frame["rewardTerms"].GetCustomDataByKey("names"))
    scope_names = tuple(per_frame["scopeEnvelopes"].GetCustomDataByKey("names"))
    return Rollout(
        sequence_name=str(info["sequence"]), hand_name=str(info["hand"]), object_name=str(info["object"]),
        fps=float(stage.GetTimeCodesPerSecond()), body_names=names, body_pose=body_pose,
        joint_q=np.zeros((T, 0), np.float32), object_pose=_read_pose(obj, T, str(path)),
        ref_keypoints=np.array([np.asarray(kp_attr.Get(t), np.float32) for t in range(T)]),
        ref_object_pose=_read_pose(ghost, T, str(path)), contacts=series("contacts", bool, len(names)),
        reward_names=reward_names, reward_terms=series("rewardTerms", np.float32, len(reward_names)),
        scope_names=scope_names, scope_envelopes=series("scopeEnvelopes", np.float32, len(scope_names)),
        world_index=int(info.get("world", -1)),
        geometry=SceneGeometry(tuple(mesh_of(p) for p in bodies), mesh_of(obj)),
    ).validate(str(path))
