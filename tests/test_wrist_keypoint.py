"""The robot's wrist keypoint is the point of the hand that the palm alignment puts on the MANO
wrist: a hand placed on a reference's palm pose has no wrist keypoint error (Inspire, Allegro),
and e_J of such a hand is the RMS of its finger pairs alone."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import dexplore_kernels as dk

from dexplore.assets import load_hand
from dexplore.data.corpus import Corpus, load_corpus
from dexplore.env import DexploreEnv, EnvConfig
from dexplore.sim.config import SimConfig

SIM = SimConfig(world_count=1, substeps=2, iterations=8, ls_iterations=4, randomize=False)


@pytest.mark.parametrize("name,spec_gap", [("inspire", 0.049), ("allegro", 0.035)])
def test_hand_on_the_reference_palm_pose_has_no_wrist_error(name, spec_gap):
    hand = load_hand(name)
    tracked = hand.tracked_keypoints  # only the wrist moves, onto the root body
    assert [k for k in tracked if k.mano_index] == [k for k in hand.keypoints if k.mano_index]
    assert [k.body for k in tracked if k.mano_index == 0] == [hand.root_body]
    corpus = load_corpus()
    env = DexploreEnv(hand, Corpus((corpus.get("box_000"),)), EnvConfig(hand=name, world_count=1, device="cpu"), SIM)
    env.reset_for_evaluation(np.array([0]))  # frame 0: palm on the reference palm pose, fingers open
    w, bank = env.world, env.bank
    names = w.keypoint_names
    col = names.index(next(k.name for k in hand.keypoints if k.mano_index == 0))
    kp = w.keypoints.numpy()[0].astype(np.float64)
    ref = bank.keypoints[0, 0].astype(np.float64)
    assert np.linalg.norm(kp[col] - ref[0]) < 1e-3
    # the model's own wrist landmark (the palm fit's input) sits where the issue measured it
    palm = w.wrist_pose.numpy()[0].astype(np.float64)
    spec_wrist = next(k for k in hand.keypoints if k.mano_index == 0)
    landmark = palm[:3] + Rotation.from_quat(palm[3:]).apply(spec_wrist.offset)
    gap = np.linalg.norm(landmark - ref[0])
    assert abs(gap - spec_gap) < 3e-3, gap
    # e_J from the training kernel: the RMS over the mapped pairs with the wrist pair at zero,
    # i.e. the one with the landmark less gap^2 / K
    a = env.bank.arrays
    dk.compute_rewards(env.seq, env.frame, w.keypoints, env.root_pose, env.obj_pose, env.surf_vec, env.contact,
                       w.actions, env.prev_action, w.joint_qd, env.prev_qd, env.control_dt, a, env.kmap,
                       env.reward_weights, env.reward_lambdas, env.reward_terms, env.reward, env.errors)
    mano = [k.mano_index for k in (next(k for k in hand.keypoints if k.name == nm) for nm in names)]
    sq = np.sum((ref[mano] - kp) ** 2, axis=1)
    e_j = float(env.errors.numpy()[0, 0])
    assert e_j == pytest.approx(np.sqrt(sq.mean()), rel=1e-4, abs=1e-5)
    with_landmark = np.sqrt((sq.sum() - sq[col] + gap**2) / len(names))
    assert with_landmark**2 - e_j**2 == pytest.approx(gap**2 / len(names), rel=0.05)
