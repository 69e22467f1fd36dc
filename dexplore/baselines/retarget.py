"""AnyTeleop offline position retargeting of a human reference onto a robot hand (Table 1's
"DexTrack w/ AnyTeleop" input), with the real ``dex-retargeting`` package.

Per frame, dex-retargeting's ``PositionOptimizer`` (its offline settings: a 6-DoF dummy free
joint carries the root, no low-pass filter, joint limits on, mimic joints through its
``MimicJointKinematicAdaptor``) places the robot links of mapping M on the human keypoints they
correspond to: every keypoint of the hand spec except the wrist (Inspire: the five fingertips;
Allegro: four fingertips and four medial links, FACTS.md section 3). The robot is the spec's URDF
view (:mod:`dexplore.assets.hand_urdf`). The first frame is warm-started with the root at the
palm-aligned pose (the spec's ``mano_wrist_to_root`` on the reference's MANO wrist frame, as the
env's palm initialization); every later frame starts from the previous solution.

The output :class:`~dexplore.data.robot_reference.RobotReference` holds the root pose and every
finger joint per frame, the tracked keypoints by forward kinematics, the object trajectory of the
human reference and two quality figures: each fingertip's distance to the human's, and the
deepest of the hand points (:func:`hand_points`) inside the object per frame.
"""

from __future__ import annotations

import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from dexplore.assets.hand_errors import HandSpecError
from dexplore.assets.hand_mano import mano_wrist_frame
from dexplore.assets.hand_spec import HandSpec
from dexplore.assets.hand_urdf import keypoint_link, write_urdf_view
from dexplore.data.processing import CONTROL_FPS, resample
from dexplore.data.reference import Reference
from dexplore.data.robot_reference import RobotReference, with_mimic
from dexplore.data.rotations import quat_mul, quat_rotate

__all__ = ["RetargetSettings", "Retargeter", "retarget_reference", "retarget_targets"]


@dataclass(frozen=True)
class RetargetSettings:
    """dex-retargeting's position-optimizer settings (defaults: its offline configs)."""

    normal_delta: float = 4e-3
    """Weight of the change from the previous frame's solution."""
    huber_delta: float = 2e-2
    """SmoothL1 beta of the keypoint distance [m]."""
    low_pass_alpha: float = 1.0
    """Output filter y <- y + alpha (x - y); 1 = none (offline)."""
    fps: float = CONTROL_FPS
    """Rate the reference is resampled to before retargeting [Hz] (the env's control rate)."""


def retarget_targets(spec: HandSpec) -> list:
    """The spec keypoints dex-retargeting places (all but the wrist); refuses a spec that cannot be
    retargeted, naming what is missing."""
    where = spec.spec_path or spec.model_path
    targets = [k for k in spec.keypoints if k.mano_index != 0]
    if not targets:
        raise HandSpecError(f"{where}: hand {spec.name!r} cannot be retargeted: its keypoints map only the wrist; "
                            f"position retargeting needs [[keypoints]] on the fingers (e.g. one per fingertip, "
                            f"mano_index 4/8/12/16/20)")
    missing = [t.name for t in spec.fingertips if t not in targets]
    if missing:
        raise HandSpecError(f"{where}: hand {spec.name!r} cannot be retargeted: fingertips {missing} map the wrist")
    return targets


class Retargeter:
    """dex-retargeting's position retargeting built once for one hand spec (see the module docstring)."""

    def __init__(self, spec: HandSpec, hand: str, settings: RetargetSettings = RetargetSettings()):
        from dex_retargeting.retargeting_config import RetargetingConfig

        self.spec, self.hand, self.settings = spec, hand, settings
        self.targets = retarget_targets(spec)
        self._tmp = tempfile.TemporaryDirectory(prefix="dexplore-urdf-")
        urdf = write_urdf_view(spec, Path(self._tmp.name) / f"{spec.name}.urdf")
        self._config_args = dict(
            type="position", urdf_path=str(urdf), add_dummy_free_joint=True,
            target_link_names=[keypoint_link(spec, k.name) for k in self.targets],
            target_link_human_indices=np.array([k.mano_index for k in self.targets]),
            target_joint_names=list(spec.actuated_joints), normal_delta=settings.normal_delta,
            huber_delta=settings.huber_delta, low_pass_alpha=settings.low_pass_alpha, has_joint_limits=True,
            ignore_mimic_joint=False)
        self._config_class = RetargetingConfig
        self.config = RetargetingConfig(**self._config_args)
        self.config_dict = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self.config.__dict__.items()
                            if k != "urdf_path"}
        self.robot = None  # the pinocchio model dex-retargeting builds, set by each retarget()

    def _fk(self, qpos: np.ndarray):
        """(root pose (7,) pos + quat xyzw, {link: position (3,)}) at dex-retargeting's ``qpos``."""
        from scipy.spatial.transform import Rotation

        r = self.robot
        r.compute_forward_kinematics(qpos)
        poses = {name: r.get_link_pose(r.get_link_index(name)) for name in self._fk_links}
        root = poses[self.spec.root_body]
        quat = Rotation.from_matrix(root[:3, :3]).as_quat()
        return np.concatenate([root[:3, 3], quat]), {n: p[:3, 3] for n, p in poses.items()}

    def retarget(self, ref: Reference) -> RobotReference:
        """Retarget ``ref`` (resampled to ``settings.fps``) frame by frame; see the module docstring."""
        spec, s = self.spec, self.settings
        if ref.side != spec.side:
            raise HandSpecError(f"{spec.spec_path or spec.model_path}: reference {ref.name!r} is a {ref.side} hand, "
                                f"hand {spec.name!r} a {spec.side} one")
        ref = ref if abs(ref.fps - s.fps) < 1e-6 else resample(ref, s.fps)
        # a fresh config per sequence: build() prepends the dummy joints to the config's own
        # target_joint_names, so a second build() of one config would list them twice
        seq = self._config_class(**{**self._config_args, "target_joint_names": list(self.spec.actuated_joints)}).build()
        self.robot = robot = seq.optimizer.robot
        names = list(robot.dof_joint_names)
        links = set(robot.model.names) | {f.name for f in robot.model.frames}
        self._fk_links = [spec.root_body] + [keypoint_link(spec, k.name) for k in spec.keypoints] + \
                         [b for b in _link_names(robot) if b != spec.root_body]
        missing = [lk for lk in self._fk_links if lk not in links]
        if missing:  # the URDF view always has them; a user URDF may lose them to pinocchio
            raise HandSpecError(f"{spec.model_path}: the URDF view lacks links {missing}")
        wpos, wquat = mano_wrist_frame(ref.keypoints[:1].astype(np.float64))
        align = np.asarray(spec.mano_wrist_to_root, np.float64)
        root_pos = wpos[0] + quat_rotate(wquat[0], align[:3])
        x, y, z, w = quat_mul(wquat[0], align[3:])
        seq.warm_start(root_pos, np.array([w, x, y, z]))  # pytransform3d quaternions are wxyz
        idx = np.array([k.mano_index for k in self.targets])
        fingers = spec.finger_joints
        col = [names.index(j) for j in fingers]
        T = ref.num_frames
        root = np.zeros((T, 7))
        q = np.zeros((T, len(fingers)))
        kp_links = {k.name: keypoint_link(spec, k.name) for k in spec.keypoints}
        tracked = spec.tracked_keypoints
        keypoints = np.zeros((T, len(tracked), 3))
        points = []
        for f in range(T):
            qpos = seq.retarget(ref.keypoints[f, idx].astype(np.float64))
            root[f], pos = self._fk(qpos)
            q[f] = qpos[col]
            for i, k in enumerate(tracked):
                if k.mano_index == 0:  # tracked wrist: the palm-aligned MANO wrist on the root body
                    keypoints[f, i] = root[f, :3] + quat_rotate(root[f, 3:], np.asarray(k.offset))
                else:
                    keypoints[f, i] = pos[kp_links[k.name]]
            points.append(_segment_points(pos, self._segments))
        q, mimic = with_mimic(q, fingers, spec.mimic_joints)  # the adaptor computed them in float64
        names_kp = [k.name for k in tracked]
        tips = [names_kp.index(t.name) for t in spec.fingertips]
        human_tips = ref.keypoints[:, [t.mano_index for t in spec.fingertips]]
        tip_err = np.linalg.norm(keypoints[:, tips] - human_tips, axis=-1)
        pen = object_penetration(np.stack(points), ref.object_pos, ref.object_quat, ref.object_id, ref.source)
        return RobotReference(
            name=ref.name, hand=self.hand, fps=ref.fps, joint_names=fingers, keypoint_names=tuple(names_kp),
            fingertip_names=tuple(t.name for t in spec.fingertips),
            mimic=mimic, root_pose=root, joint_q=q, keypoints=keypoints, object_pos=ref.object_pos, object_quat=ref.object_quat,
            object_id=absolute_object_id(ref), human_fingertips=human_tips, fingertip_error=tip_err, penetration=pen,
            source=f"retarget:{ref.source or ref.name}",
            meta={"producer": "dexplore-retarget (dex-retargeting position optimizer)",
                  "retarget_settings": asdict(s), "dex_retargeting": self.config_dict,
                  "human_reference": ref.name, "split": ref.meta.get("split")})

    @property
    def _segments(self) -> list[tuple[str, str]]:
        """(parent, child) link pairs of the view's movable joints: the bones whose points the
        penetration figure checks."""
        return self.__dict__.setdefault("_segs", _bones(self.robot, self.spec))


def _link_names(robot) -> list[str]:
    return [f.name for f in robot.model.frames if f.type == _body_frame_type()]


def _body_frame_type():
    import pinocchio as pin

    return pin.FrameType.BODY


def _bones(robot, spec: HandSpec) -> list[tuple[str, str]]:
    """(parent body, child body) of every joint of the pinocchio model below the root link."""
    m = robot.model
    body_of_joint = {}
    for f in m.frames:
        if f.type == _body_frame_type():
            body_of_joint.setdefault(int(f.parentJoint), f.name)
    bones = []
    for j in range(1, m.njoints):
        parent, child = body_of_joint.get(int(m.parents[j])), body_of_joint.get(j)
        if parent and child and not m.names[j].startswith("dummy_"):
            bones.append((parent, child))
    for k in spec.keypoints:  # each body to its keypoints (the fingertips' bone ends)
        bones.append((k.body, keypoint_link(spec, k.name)))
    return bones


def _segment_points(pos: dict, bones: list[tuple[str, str]], per_bone: int = 4) -> np.ndarray:
    """Points along every bone, its two ends included [m] (P, 3)."""
    t = np.linspace(0.0, 1.0, per_bone)[:, None]
    return np.concatenate([pos[a] + t * (pos[b] - pos[a]) for a, b in bones if a in pos and b in pos])


def absolute_object_id(ref: Reference) -> str:
    """``ref.object_id`` with a mesh path relative to the reference file made absolute (a robot
    reference made from it may be saved elsewhere); a library name as it is."""
    p = Path(ref.object_id)
    if ref.source and not p.is_absolute() and (Path(ref.source).parent / p).is_file():
        return str((Path(ref.source).parent / p).resolve())
    return ref.object_id


def object_penetration(points: np.ndarray, obj_pos: np.ndarray, obj_quat: np.ndarray, object_id: str,
                       source: str | None = None) -> np.ndarray:
    """Deepest point of ``points`` (T, P, 3) [m, world] inside the object mesh at each frame's pose
    (T,) [m], the poses about the mesh file's origin (as references give them); 0 where every point
    is outside. ``object_id``: a library or family object name, or a
    mesh path (relative to the folder of ``source``, the reference file)."""
    import trimesh

    from dexplore.assets.meshes import load_mesh
    from dexplore.assets.objects import known_object_names, object_mesh
    from dexplore.data.rotations import quat_conj

    if object_id in known_object_names():
        mesh = object_mesh(object_id)
    else:
        p = Path(object_id)
        mesh = load_mesh(p if p.is_absolute() or not source else Path(source).parent / p)
    T, P, _ = points.shape
    q = np.repeat(quat_conj(np.asarray(obj_quat, np.float64))[:, None], P, 1)
    local = quat_rotate(q, points - np.asarray(obj_pos, np.float64)[:, None])  # about the file's origin
    local = local + np.asarray(mesh.metadata.get("file_origin", (0.0, 0.0, 0.0)))  # load_mesh centres the mesh
    depth = trimesh.proximity.signed_distance(mesh, local.reshape(-1, 3)).reshape(T, P)  # > 0 inside
    return np.maximum(depth.max(1), 0.0)


def retarget_reference(ref: Reference, spec: HandSpec, hand: str,
                       settings: RetargetSettings = RetargetSettings()) -> RobotReference:
    """One-shot :meth:`Retargeter.retarget`."""
    return Retargeter(spec, hand, settings).retarget(ref)
