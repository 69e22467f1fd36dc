"""The strict tracker (``EnvConfig.task = "strict"``): Table 1's DexTrack-style baseline.

DexTrack's homotopy and imitation parts are not public; this is what the comparison needs, in our
env, physics, learner and evaluation: PPO tracking a *robot* reference (``RobotReference``: root
pose, finger joint angles, object trajectory) with fixed, tight termination thresholds and none of
RSE's scopes. Against :class:`DexploreEnv`'s own task it changes only inputs and switches:

- The reference bank is built from a stand-in human-format reference per robot reference
  (:func:`stand_in_reference`): its MANO keypoints at the mapped indices are the robot reference's
  own keypoints, so the keypoint reward, criterion I and the goal observation track the robot
  reference's wrist and fingers; the bank's root pose (palm initialization, goal) and wrist
  rotation (rotation reward) are replaced by the robot reference's root pose
  (:func:`apply_robot_targets`).
- A joint-angle term, ``strict_joint_weight * exp(-strict_joint_lambda * e_q^2)``, is added to the
  reward (``dexplore_kernels.joint_tracking_reward``).
- The observation row is the main task's followed by, per goal horizon, the robot reference's
  joint angles minus the hand's and its root position minus the hand's in the root frame
  (``dexplore_kernels.build_strict_observations``; layout in ``docs/table1-baselines.md``).
- :func:`strict_env_config`: terminations I-III only, at ``strict_thresholds`` (frozen envelopes),
  D and contact terms and criteria off, uniform kinematic weight, no start cache, uniform starts.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import warp as wp

from dexplore.data.corpus import Corpus, SEQUENCE_SPLITS, _hash_split
from dexplore.data.reference import Reference
from dexplore.data.robot_reference import RobotReference, RobotReferenceError, load_robot_references
from dexplore.data.rotations import quat_conj, quat_mul, quat_rotate

from .config import EnvConfig

__all__ = ["STRICT_ENABLED", "RobotCorpus", "robot_corpus", "load_robot_corpus", "stand_in_reference",
           "strict_env_config", "apply_robot_targets"]

STRICT_ENABLED = (1, 1, 1, 0, 0)
"""Criteria I-V the strict tracker terminates on: keypoints, object position, object rotation."""
_OFF = 1.0e3  # envelope of the criteria that are off (never reached)


def strict_env_config(cfg: EnvConfig) -> EnvConfig:
    """The config :class:`DexploreEnv` runs the strict task with (see the module docstring)."""
    w = list(cfg.reward_weights)
    w[4] = w[5] = 0.0  # surface vectors, contacts: the robot reference has neither
    kp, pos, rot = cfg.strict_thresholds
    return replace(cfg, rse=False, kappa_fixed=(kp, pos, rot, _OFF, _OFF), start_cache=False, prioritized=False,
                   reward_weights=tuple(w))


@dataclass(frozen=True, eq=False)
class RobotCorpus(Corpus):
    """A corpus of robot references: ``robot`` parallel to the stand-in ``references``."""

    robot: tuple[RobotReference, ...] = ()

    def _take(self, keep: list[int]) -> "RobotCorpus":
        return RobotCorpus(tuple(self.references[i] for i in keep), tuple(self.splits[i] for i in keep), self.info,
                           tuple(self.robot[i] for i in keep))


def _where(robot: RobotReference) -> str:
    return robot.origin or f"robot reference {robot.name!r}"


def stand_in_reference(robot: RobotReference, hand) -> Reference:
    """The human-format reference the bank is built from: MANO keypoint ``k.mano_index`` of every
    tracked keypoint ``k`` of ``hand`` is the robot reference's keypoint; the unmapped ones sit at
    the tracked wrist (index 5, 9 and 13 a centimetre off it along the root's +y, +z and -y, so the
    MANO wrist frame stays defined; the bank's root pose is replaced anyway)."""
    tracked = hand.tracked_keypoints
    if tuple(k.name for k in tracked) != robot.keypoint_names:
        raise RobotReferenceError(f"{_where(robot)}: keypoint_names: {list(robot.keypoint_names)} are not hand "
                                  f"{hand.name!r}'s keypoints {[k.name for k in tracked]}")
    if tuple(robot.joint_names) != tuple(hand.finger_joints):
        raise RobotReferenceError(f"{_where(robot)}: joint_names: {list(robot.joint_names)} are not hand "
                                  f"{hand.name!r}'s finger joints {list(hand.finger_joints)}")
    T = robot.num_frames
    wrist = robot.keypoints[:, [k.mano_index for k in tracked].index(0)].astype(np.float64)
    rot = robot.root_pose[:, 3:].astype(np.float64)
    kp = np.repeat(wrist[:, None], 21, 1)
    for idx, axis in ((5, (0, 0.01, 0)), (9, (0, 0, 0.01)), (13, (0, -0.01, 0))):
        kp[:, idx] = wrist + quat_rotate(rot, np.broadcast_to(np.array(axis), (T, 3)))
    for i, k in enumerate(tracked):
        kp[:, k.mano_index] = robot.keypoints[:, i]
    rots = np.zeros((T, 16, 4), np.float32)
    rots[..., 3] = 1.0
    return Reference(name=robot.name, keypoints=kp, joint_rotations=rots, object_pos=robot.object_pos,
                     object_quat=robot.object_quat, object_id=robot.object_id, fps=robot.fps, side=hand.side,
                     meta={"robot_reference": robot.source, "split": robot.meta.get("split")})


def robot_corpus(robots, hand, splits=None) -> RobotCorpus:
    """A :class:`RobotCorpus` of ``robots`` for ``hand``; splits from each one's ``meta["split"]``
    (``unseen_objects`` included, so held-out objects stay held out; else the name hash, as human
    corpora)."""
    robots = tuple(robots)
    if splits is None:
        splits = tuple(r.meta.get("split") if r.meta.get("split") in SEQUENCE_SPLITS else _hash_split(r.name)
                       for r in robots)
    return RobotCorpus(tuple(stand_in_reference(r, hand) for r in robots), tuple(splits), {}, robots)


def load_robot_corpus(folder: str | Path | None, hand) -> RobotCorpus:
    """Every robot reference of ``folder`` (``dexplore-retarget`` or the rollout export writes them)."""
    if folder is None:
        raise RobotReferenceError("task 'strict' tracks robot references: give --corpus FOLDER of them "
                                  "(written by dexplore-retarget --out FOLDER)")
    return robot_corpus(load_robot_references(folder), hand)


def apply_robot_targets(bank, robots, hand, control_fps: float, device) -> wp.array:
    """Replace ``bank``'s root pose and wrist rotation by the robot references' (in bank order) and
    return their joint angles as a (S, F_max, J) float32 device array (last frame repeated)."""
    by_name = {r.name: r for r in robots}
    S, F = len(bank.names), bank.frames_max
    J = hand.num_finger_dofs
    root = np.zeros((S, F, 7), np.float32)
    q = np.zeros((S, F, J), np.float32)
    align = np.asarray(hand.mano_wrist_to_root[3:], np.float64)
    for i, name in enumerate(bank.names):
        r = by_name[name]
        if abs(r.fps - control_fps) > 1e-6:
            raise RobotReferenceError(f"{_where(r)}: fps: {r.fps} Hz, the env runs at {control_fps} Hz (retarget with "
                                      f"--fps {control_fps:g})")
        T = r.num_frames
        root[i, :T], q[i, :T] = r.root_pose, r.joint_q
        root[i, T:], q[i, T:] = r.root_pose[-1], r.joint_q[-1]
    bank.root_pose = root
    # the rotation reward compares the root with wrist_rot * align: so wrist_rot = root * align^-1
    wquat = quat_mul(root[..., 3:].astype(np.float64), np.broadcast_to(quat_conj(align), root[..., 3:].shape))
    bank.wrist_quat = wquat.astype(np.float32)
    with wp.ScopedDevice(device):
        bank.arrays = replace(bank.arrays, wrist_rot=wp.array(bank.wrist_quat, dtype=wp.quat))
        bank.arrays.validate()
        return wp.array(q, dtype=float)
