"""Two CPU ranks (gloo, torch.multiprocessing.spawn) train the toy env: the replicas must
stay bit-identical, counters and normalizer stats merge, and group resume is exact."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import torch.multiprocessing as mp

from dist_helpers import gloo_rank
from test_learn_toy_env import PointEnv
from dexplore.learn import OnPolicyRunner, PPOConfig, RunnerConfig
from dexplore.learn.distributed import sync_tensors_
from dexplore.learn.normalizer import EmpiricalNormalizer

WORLD, NUM_ENVS = 2, 8
CFG = PPOConfig(num_steps_per_env=8, num_mini_batches=2, num_learning_epochs=2, actor_hidden_dims=(16, 16),
                critic_hidden_dims=(16, 16))
RCFG = RunnerConfig(seed=5, save_interval=2, progress_bar=False, tensorboard=False)


def _rank_batches(rank: int) -> list[np.ndarray]:
    rng = np.random.default_rng(rank)
    return [rng.normal(rank * 3.0, 1.0 + rank, size=(4 + 7 * rank + i, 3)) for i in range(2)]


def _worker(rank: int, tmp: str) -> None:
    torch.set_num_threads(1)
    with gloo_rank(rank, WORLD, tmp):
        norm = EmpiricalNormalizer(3)
        for b in _rank_batches(rank):
            norm.update(torch.tensor(b), sync=sync_tensors_)
        run = Path(tmp) / "run"
        runner = OnPolicyRunner(PointEnv(NUM_ENVS, seed=100 + rank), CFG, run, RCFG)
        first_draw = torch.rand(1)
        runner.learn(4)
        runner.close()
        # the whole group resumes from rank 0's iteration-2 file with fresh objects
        fresh = OnPolicyRunner(PointEnv(NUM_ENVS, seed=999), CFG, run, RCFG)
        fresh.resume(run / "checkpoints" / "model_000002.pt")
        fresh.learn(4)
        fresh.close()
        torch.save({"norm": norm.state_dict(), "draw": first_draw, "model": runner.actor_critic.state_dict(),
                    "obs_norm": runner.normalizer.state_dict(), "counts": runner.env.out_counts,
                    "local": runner.env.local_out, "resumed_model": fresh.actor_critic.state_dict(),
                    "resumed_env": fresh.env.state_dict()}, Path(tmp) / f"rank{rank}.pt")


def test_two_ranks_stay_identical_and_merge(tmp_path: Path):
    mp.spawn(_worker, args=(str(tmp_path),), nprocs=WORLD, join=True)
    r0, r1 = (torch.load(tmp_path / f"rank{r}.pt", weights_only=True) for r in range(WORLD))
    # the normalizer of every rank holds the stats of all ranks' data (parallel formula)
    allx = np.concatenate([b for r in range(WORLD) for b in _rank_batches(r)])
    for r in (r0, r1):
        assert r["norm"]["count"].item() == len(allx)
        np.testing.assert_allclose(r["norm"]["mean"].numpy(), allx.mean(0), rtol=1e-12)
        np.testing.assert_allclose((r["norm"]["m2"] / r["norm"]["count"]).numpy(), allx.var(0), rtol=1e-10)
    assert not torch.equal(r0["draw"], r1["draw"])  # seed + rank: different streams
    assert not torch.equal(r0["local"], r1["local"])  # ... and different experience
    for k in r0["model"]:
        assert torch.equal(r0["model"][k], r1["model"][k]), k  # yet the same replica
    for k in r0["obs_norm"]:
        assert torch.equal(r0["obs_norm"][k], r1["obs_norm"][k]), k
    assert r0["obs_norm"]["count"].item() == WORLD * NUM_ENVS * CFG.num_steps_per_env * 4
    # env counters: every rank holds the sum of all ranks' increments
    assert r0["local"].sum() > 0
    torch.testing.assert_close(r0["counts"], r0["local"] + r1["local"], rtol=0, atol=0)
    torch.testing.assert_close(r1["counts"], r0["counts"], rtol=0, atol=0)
    # resume of the group is exact: same weights and (per rank) the same env state
    for r in (r0, r1):
        for k in r["model"]:
            assert torch.equal(r["model"][k], r["resumed_model"][k]), k
    assert torch.equal(r0["resumed_env"]["out_counts"], r0["counts"])
