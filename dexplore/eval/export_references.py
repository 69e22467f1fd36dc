"""Rollouts of a trained policy as robot references (Table 1's "DexTrack w/ Ours" input): the
robot's own root pose, finger joint angles, keypoints and object pose at every frame of an
evaluation rollout (``evaluate(..., record=True)``), in the format of ``dexplore/data/ROBOT_FORMAT.md``.

Object poses are written about the mesh file's origin, as references give them (the sim's are
about the volume centroid), and a mesh path relative to the human reference is made absolute.
Mimic joints are set to ``multiplier * driver + offset`` (the PD-driven simulation keeps them close to,
not exactly on, that; the strict tracker targets them so). ``fingertip_error`` is against the human
reference's fingertips; ``penetration`` checks the tracked keypoints inside the object.
"""

from __future__ import annotations

import numpy as np

from dexplore.data.robot_reference import RobotReference, with_mimic

__all__ = ["rollouts_as_robot_references"]


def rollouts_as_robot_references(result: dict, hand, hand_name: str, corpus, source: str,
                                 failed: bool = False) -> list[RobotReference]:
    """One robot reference per successful recorded rollout of ``result`` (from ``evaluate(...,
    record=True)`` on ``corpus``), and per failed one too with ``failed``: a failed rollout's object
    path (an object dropped or left on the table, say) is no demonstration of the task, and a
    tracker trained on it would be judged against that path. ``source`` names the policy (its
    checkpoint). Repeat k > 0 of a sequence is named ``<sequence>-r<k>``; ``meta`` records the
    split, the rollout's success, why it failed (``ended_by``) and its repeat."""
    from dexplore.baselines.retarget import absolute_object_id, object_penetration
    from dexplore.data.rotations import quat_rotate

    refs = {r.name: r for r in corpus.references}
    splits = dict(zip(corpus.names, corpus.splits))
    out = []
    fingers = list(hand.finger_joints)
    names = [k.name for k in hand.tracked_keypoints]
    rows = result["sequences"]
    if len(rows) != len(result["rollouts"]):
        raise ValueError(f"rollouts_as_robot_references: {len(result['rollouts'])} rollouts for {len(rows)} "
                         f"result rows (evaluate(..., record=True) gives one per row)")
    for row, roll in zip(rows, result["rollouts"]):
        if not (row["success"] or failed):
            continue
        ref = refs[roll["name"]]
        repeat = int(row.get("repeat", 0))
        q, mimic = with_mimic(roll["joint_q"], fingers, hand.mimic_joints)
        obj = np.array(roll["object_pose_from_0"], np.float64)
        origin = np.asarray(roll.get("object_file_origin", (0.0, 0.0, 0.0)), np.float64)
        obj[:, :3] += quat_rotate(obj[:, 3:], np.broadcast_to(origin, obj[:, :3].shape))  # about the file's origin
        obj = obj.astype(np.float32)
        kp = roll["keypoints"]
        tips = [names.index(t.name) for t in hand.fingertips]
        err = np.linalg.norm(kp[:, tips] - roll["human_fingertips"], axis=-1)
        pen = object_penetration(kp, obj[:, :3], obj[:, 3:], ref.object_id, ref.source)
        out.append(RobotReference(
            name=ref.name if repeat == 0 else f"{ref.name}-r{repeat}", hand=hand_name, fps=result.get("fps", 30.0), joint_names=tuple(fingers),
            keypoint_names=tuple(names), fingertip_names=tuple(t.name for t in hand.fingertips),
            mimic=mimic, root_pose=roll["root_pose"], joint_q=q, keypoints=kp, object_pos=obj[:, :3], object_quat=obj[:, 3:],
            object_id=absolute_object_id(ref), human_fingertips=roll["human_fingertips"], fingertip_error=err, penetration=pen, source=f"rollout:{source}",
            meta={"producer": "dexplore-eval rollout export", "split": splits.get(ref.name),
                  "success": bool(row["success"]), "ended_by": str(row.get("ended_by", "")), "repeat": repeat}))
    return out
