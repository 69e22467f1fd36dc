"""Two CPU ranks (gloo) train the real DexploreEnv on the smallest world (2 worlds each, one
short sequence): the ranks end with identical policy parameters and identical, merged RSE
scope counters (each rank's increments summed), as `dexplore-train` under torchrun does."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import torch
import torch.multiprocessing as mp
import warp as wp

from dist_helpers import gloo_rank

WORLD = 2


def _worker(rank: int, tmp: str) -> None:
    torch.set_num_threads(1)
    with gloo_rank(rank, WORLD, tmp):
        wp.config.log_level = wp.LOG_WARNING
        from dexplore.assets import load_hand
        from dexplore.cli.train import make_env
        from dexplore.learn.train_config import load_preset
        from dexplore.data.corpus import Corpus, load_corpus
        from dexplore.learn import OnPolicyRunner, PPOConfig

        c = load_corpus()
        corpus = Corpus((c.get("box_000"), c.get("cylinder_000")))
        cfg = load_preset("quickstart")
        cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, world_count=4, device="cpu",
                                                               seed=cfg.env.seed + 1000 * rank),
                                  sim=dataclasses.replace(cfg.sim, substeps=2, iterations=6, ls_iterations=3))
        env = make_env(cfg, corpus, load_hand("inspire"), rank, WORLD)
        assert env.num_envs == 2
        ppo = PPOConfig(num_steps_per_env=6, num_mini_batches=2, num_learning_epochs=2, actor_hidden_dims=(32,),
                        critic_hidden_dims=(32,))
        runner = OnPolicyRunner(env, ppo, Path(tmp) / "run",
                                dataclasses.replace(cfg.runner, progress_bar=False, tensorboard=False, seed=3))
        runner.learn(2)
        runner.close()
        torch.save({"model": runner.actor_critic.state_dict(), "visits": wp.to_torch(env.scopes.visits).clone(),
                    "fails": wp.to_torch(env.scopes.fails).clone(), "seq": wp.to_torch(env.seq).clone()},
                   Path(tmp) / f"rank{rank}.pt")


def test_two_ranks_real_env(tmp_path: Path):
    mp.spawn(_worker, args=(str(tmp_path),), nprocs=WORLD, join=True)
    r0, r1 = (torch.load(tmp_path / f"rank{r}.pt", weights_only=True) for r in range(WORLD))
    for k in r0["model"]:
        assert torch.equal(r0["model"][k], r1["model"][k]), k
    assert torch.equal(r0["visits"], r1["visits"]) and torch.equal(r0["fails"], r1["fails"])
    # merged: 2 iterations x 6 steps x 2 worlds per rank x 2 ranks visits, before decay
    # (counts decay by 0.99 at each of the 2 updates, so the total lies in [0.98, 1] x 48)
    total = float(r0["visits"].sum())
    assert 0.98 * 48 - 1e-3 <= total <= 48 + 1e-3
    # each rank tracked its own share of the sequences (rank r: sequences r::2)
    assert set(r0["seq"].tolist()) == {0} and set(r1["seq"].tolist()) == {1}
