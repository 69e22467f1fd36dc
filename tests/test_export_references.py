"""Evaluation rollouts exported as robot references (the strict tracker's "w/ Ours" input): one per
successful rollout (the failed ones on request), every frame, mimic joints on their drivers,
readable back; repeats get their own names, and the meta says how each rollout ended."""

from __future__ import annotations

import numpy as np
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
