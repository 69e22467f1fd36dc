"""Evaluation with several rollouts per sequence (``evaluate(repeats=K, perturb=r)``), on CPU:
repeat 0 starts where a single evaluation starts, the others within r of it; one row per
rollout; the overall row pools them, with per-repeat rates and their standard error."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dexplore.assets import load_hand
from dexplore.data.corpus import Corpus, load_corpus
from dexplore.data.processing import trim
from dexplore.env import EnvConfig
from dexplore.eval.metrics import SuccessCriteria, frame_errors, sequence_result
from dexplore.eval.rollout import evaluate
from dexplore.sim.config import SimConfig

SIM = SimConfig(world_count=1, substeps=2, iterations=8, ls_iterations=4)


class HoldStill:
    """Zero wrist residual, open fingers; records the palm positions it first acts on."""

    def bind(self, env):
        self.env, self.start = env, None

    def __call__(self, obs):
        if self.start is None:
            self.start = self.env.world.torch_views()["wrist_pose"].numpy()[:, :3].copy()
            self.bank_root = self.env.bank.root_pose[self.env.seq.numpy(), 0, :3].copy()
        a = torch.zeros(obs.shape[0], self.env.num_actions)
        a[:, 6:] = -1.0
        return a


def test_repeats_start_near_the_single_start_and_pool_their_rollouts():
    corpus = Corpus(tuple(trim(load_corpus().get(n), 0, 12) for n in ("box_000", "cylinder_000")))  # 11 steps
    policy = HoldStill()
    res = evaluate(policy, load_hand("inspire"), corpus, EnvConfig(device="cpu"), SIM, repeats=3, perturb=0.004,
                   seed=5, record=True)
    m, k = 2, 3
    start, root = policy.start, policy.bank_root
    np.testing.assert_allclose(start[:m], root[:m], atol=1e-4)  # repeat 0: the palm initialization
    moved = np.linalg.norm(start[m:] - root[m:], axis=1)
    assert (moved > 1e-4).all() and (moved <= 0.004 + 1e-4).all()
    rows = res["sequences"]
    assert len(rows) == m * k and [r["repeat"] for r in rows] == [0, 0, 1, 1, 2, 2]
    assert [r["name"] for r in rows] == ["box_000", "cylinder_000"] * k
    o = res["overall"]
    assert o["sequences"] == m and o["rollouts"] == m * k and o["repeats"] == k
    assert o["success_rate"] == pytest.approx(100.0 * np.mean([r["success"] for r in rows]))
    per = [100.0 * np.mean([r["success"] for r in rows if r["repeat"] == j]) for j in range(k)]
    assert o["success_rate_per_repeat"] == pytest.approx(per)
    assert o["success_rate_sem"] == pytest.approx(np.std(per, ddof=1) / np.sqrt(k))
    # the recorded arrays are what the metrics were computed from
    assert [r["name"] for r in res["rollouts"]] == [r["name"] for r in rows]
    for row, ro in zip(rows, res["rollouts"]):
        t = len(ro["frames"])
        assert t == 11 and ro["object_pose"].shape == ro["ref_object_pose"].shape == (t, 7)
        assert ro["fingertips"].shape == ro["ref_fingertips"].shape and ro["fingertips"].shape[0] == t
        e = frame_errors(ro["object_pose"][:, :3], ro["object_pose"][:, 3:], ro["ref_object_pose"][:, :3],
                         ro["ref_object_pose"][:, 3:], ro["fingertips"], ro["ref_fingertips"])
        again = sequence_result(row["name"], e, t, SuccessCriteria())
        assert (again.success, again.frames_played, again.ended_by) == (row["success"], row["frames_played"],
                                                                        row["ended_by"])
        assert again.translation_err == pytest.approx(row["translation_err"])


def test_repeats_need_a_perturbation():
    corpus = Corpus((load_corpus().get("box_000"),))
    with pytest.raises(ValueError, match="perturbation"):
        evaluate(HoldStill(), load_hand("inspire"), corpus, EnvConfig(device="cpu"), SIM, repeats=2)
    with pytest.raises(ValueError, match="repeats must be >= 1"):
        evaluate(HoldStill(), load_hand("inspire"), corpus, EnvConfig(device="cpu"), SIM, repeats=0)
