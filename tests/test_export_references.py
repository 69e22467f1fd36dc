"""Evaluation rollouts exported as robot references (the strict tracker's "w/ Ours" input): one per
successful rollout (the failed ones on request), every frame, mimic joints on their drivers,
readable back; repeats get their own names, and the meta says how each rollout ended."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dexplore.assets import load_hand
from dexplore.data.corpus import Corpus, default_corpus_path, load_corpus
from dexplore.data.processing import trim
from dexplore.data.robot_reference import load_robot_reference, save_robot_reference
from dexplore.env import EnvConfig
from dexplore.eval.export_references import rollouts_as_robot_references
from dexplore.eval.metrics import SuccessCriteria
from dexplore.eval.rollout import evaluate
from dexplore.sim.config import SimConfig


def test_rollout_export_round_trip(tmp_path):
    hand = load_hand("inspire")
    ref = trim(load_corpus(default_corpus_path()).references[0], 0, 6)
    corpus = Corpus((ref,), ("train",))
    policy = lambda obs: torch.zeros(obs.shape[0], hand.num_actions)  # noqa: E731
    result = evaluate(policy, hand, corpus, EnvConfig(hand="inspire", world_count=1, device="cpu"),
                      SimConfig(world_count=1), record=True)
    (robot,) = rollouts_as_robot_references(result, hand, "inspire", corpus, "zero-policy")
    assert robot.num_frames == ref.num_frames and robot.meta["split"] == "train"
    np.testing.assert_allclose(robot.object_pos[1:], result["rollouts"][0]["object_pose"][:, :3])
    np.testing.assert_array_equal(robot.human_fingertips, ref.keypoints[:, [t.mano_index for t in hand.fingertips]])
    q = robot.joint_q
    for m in hand.mimic_joints:
        np.testing.assert_allclose(q[:, robot.joint_names.index(m.joint)],
                                   m.multiplier * q[:, robot.joint_names.index(m.driver)] + m.offset, atol=1e-6)
    back = load_robot_reference(save_robot_reference(robot, tmp_path / "r.npz"))
    np.testing.assert_array_equal(back.joint_q, robot.joint_q)
    np.testing.assert_array_equal(back.root_pose, robot.root_pose)


def test_failed_rollouts_are_left_out_unless_asked_for_and_repeats_keep_their_own_names():
    hand = load_hand("inspire")
    ref = trim(load_corpus(default_corpus_path()).references[0], 0, 6)
    corpus = Corpus((ref,), ("train",))
    policy = lambda obs: torch.zeros(obs.shape[0], hand.num_actions)  # noqa: E731
    env_cfg, sim_cfg = EnvConfig(hand="inspire", device="cpu"), SimConfig(world_count=2)
    result = evaluate(policy, hand, corpus, env_cfg, sim_cfg, repeats=2, perturb=0.002, record=True,
                      criteria=SuccessCriteria(max_finger_err=1e-4))  # no hand tracks this closely
    assert not any(r["success"] for r in result["sequences"])
    assert rollouts_as_robot_references(result, hand, "inspire", corpus, "zero-policy") == []
    robots = rollouts_as_robot_references(result, hand, "inspire", corpus, "zero-policy", failed=True)
    assert [r.name for r in robots] == [ref.name, f"{ref.name}-r1"]
    assert [(r.meta["success"], r.meta["ended_by"], r.meta["repeat"]) for r in robots] == [
        (False, "fingers", 0), (False, "fingers", 1)]
    np.testing.assert_allclose(robots[1].root_pose, result["rollouts"][1]["root_pose"])


def test_user_mesh_rollout_exports_poses_about_the_file_origin_and_an_absolute_path(tmp_path):
    """A mesh whose file origin is not its centroid: the sim plays the object about its centroid,
    the export writes it back about the file's origin (as the human reference has it), so the
    object at rest exports where the reference put it; the relative mesh path becomes absolute,
    and penetration is measured in the file's frame."""
    import trimesh

    from dexplore.baselines.retarget import object_penetration
    from dexplore.data.reference import load_reference, save_reference

    box = trimesh.creation.box(extents=(0.06, 0.05, 0.04))
    box.apply_translation([0.1, 0.0, 0.0])  # the file's origin is 10 cm off the centroid
    box.export(tmp_path / "offbox.obj")
    hand = load_hand("inspire")
    human = trim(load_corpus(default_corpus_path()).get("box_000"), 0, 6)  # approach: the box at rest
    upright = np.tile(np.array([0.0, 0.0, 0.0, 1.0], np.float32), (human.num_frames, 1))
    human = human.replace(object_id="offbox.obj", object_pos=human.object_pos - [0.1, 0.0, 0.0], object_quat=upright)
    ref = load_reference(save_reference(human, tmp_path / "seq.npz"))
    corpus = Corpus((ref,), ("train",))
    policy = lambda obs: torch.zeros(obs.shape[0], hand.num_actions)  # noqa: E731
    result = evaluate(policy, hand, corpus, EnvConfig(hand="inspire", world_count=1, device="cpu"),
                      SimConfig(world_count=1), record=True)
    (robot,) = rollouts_as_robot_references(result, hand, "inspire", corpus, "zero-policy", failed=True)
    assert robot.object_id == str((tmp_path / "offbox.obj").resolve())
    sim = result["rollouts"][0]["object_pose_from_0"][:, :3]  # about the centroid: 10 cm along x
    np.testing.assert_allclose(sim[:, 0] - ref.object_pos[:, 0], 0.1, atol=1e-3)
    np.testing.assert_allclose(robot.object_pos[:, :2], ref.object_pos[:, :2], atol=1e-3)  # the file's frame
    assert np.abs(robot.object_pos[:, 2] - ref.object_pos[:, 2]).max() < 0.01  # the box settles on the table
    inside = ref.object_pos[:1, None] + np.array([[[0.1, 0.0, 0.01], [0.1, 0.0, 0.03]]])  # 1 cm deep, 1 cm out
    depth = object_penetration(inside, ref.object_pos[:1], ref.object_quat[:1], robot.object_id)
    assert depth[0] == pytest.approx(0.01, abs=1e-4)
