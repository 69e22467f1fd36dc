"""OnPolicyRunner: collect rollouts from a VecEnv, update PPO, log, checkpoint, resume.

The env follows rsl_rl's VecEnv contract: num_envs, num_obs, num_actions, device;
reset() -> obs (N, num_obs); step(actions (N, A) in [-1, 1]) -> (obs, reward (N,),
done (N,), extras) with extras["time_outs"] (N,) bool and extras["log"] {name: scalar}.
Optional env hooks: state_dict()/load_state_dict() (saved per rank in every checkpoint),
scope_counters() -> list of tensors of count increments, sum-reduced across ranks in place
once per iteration, then on_scope_counters_synced() so the env can fold them in.

Step hooks (``add_step_hook``): callables ``fn(env, step_index)`` run on rank 0 right after
each ``env.step`` of the rollout collection (``step_index`` counts this runner's env steps
from 0); e.g. the live viewer. They run inside the collection loop, so they must be cheap."""

from __future__ import annotations

import json
import random
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dexplore.learn import distributed
from dexplore.learn.checkpoint import (atomic_write, capture_rng_state, latest_checkpoint, load_checkpoint,
                                       restore_rng_state, save_checkpoint, write_latest)
from dexplore.learn.config import PPOConfig, RunnerConfig, config_to_dict
from dexplore.learn.episodes import EpisodeStats
from dexplore.learn.errors import CheckpointError, LearnConfigError
from dexplore.learn.logger import METRICS_FILE, RunLogger, truncate_lines
from dexplore.learn.models import ActorCritic, InferencePolicy
from dexplore.learn.normalizer import EmpiricalNormalizer
from dexplore.learn.ppo import PPO
from dexplore.learn.storage import RolloutStorage, bootstrap_time_outs

CHECKPOINT_DIR = "checkpoints"


def seed_everything(seed: int) -> None:
    """Seed torch (CPU and CUDA), numpy's global RNG and python's random."""
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    random.seed(seed)


def _to_cpu(obj: Any) -> Any:
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu()
    if isinstance(obj, Mapping):
        return {k: _to_cpu(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(_to_cpu(v) for v in obj)
    return obj


class OnPolicyRunner:
    """PPO training of env's policy, writing to run_dir (rank 0 only): config.json,
    metrics.jsonl, tensorboard/, checkpoints/model_<iteration>.pt and checkpoints/latest."""

    def __init__(self, env, cfg: PPOConfig, run_dir: str | Path, runner_cfg: RunnerConfig = RunnerConfig(),
                 extra_state: Mapping[str, Any] | None = None):
        """extra_state: {name: object with state_dict()/load_state_dict()} saved in every
        checkpoint; default {"env": env} when the env has state_dict."""
        self.env, self.cfg, self.runner_cfg = env, cfg.validate(), runner_cfg.validate()
        self.run_dir = Path(run_dir)
        self.checkpoint_dir = self.run_dir / CHECKPOINT_DIR
        self.rank, self.world_size = distributed.rank(), distributed.world_size()
        self.is_main = self.rank == 0
        self.device = torch.device(env.device)
        n, t = int(env.num_envs), cfg.num_steps_per_env
        if (n * t) % cfg.num_mini_batches:
            raise LearnConfigError(f"PPOConfig.num_mini_batches={cfg.num_mini_batches} must divide "
                                   f"num_steps_per_env * num_envs = {t} * {n}")
        if self.device.type == "cuda" and runner_cfg.tf32:
            torch.backends.cuda.matmul.allow_tf32 = True
            torch.backends.cudnn.allow_tf32 = True
        torch.manual_seed(runner_cfg.seed)  # the same initial weights on every rank
        per_action = tuple(cfg.init_noise_std_per_action)
        if per_action and len(per_action) != int(env.num_actions):
            raise LearnConfigError(f"PPOConfig.init_noise_std_per_action has {len(per_action)} entries, but the env "
                                   f"has {int(env.num_actions)} actions")
        self.actor_critic = ActorCritic(env.num_obs, env.num_actions, cfg.actor_hidden_dims, cfg.critic_hidden_dims,
                                        cfg.activation, per_action or cfg.init_noise_std).to(self.device)
        self.actor_critic.log_std.requires_grad_(cfg.learn_noise_std)  # PPO optimizes what requires grad
        distributed.broadcast_module_(self.actor_critic)
        self.normalizer = EmpiricalNormalizer(env.num_obs, enabled=cfg.normalize_observations).to(self.device)
        self.value_normalizer = EmpiricalNormalizer(1, clip=None, enabled=cfg.normalize_value).to(self.device)
        """Running stats of the returns; the critic predicts returns normalized by them."""
        self.ppo = PPO(self.actor_critic, cfg)
        self.storage = RolloutStorage(t, n, env.num_obs, env.num_actions, self.device)
        self.episodes = EpisodeStats(n, self.device)
        if extra_state is None:
            extra_state = {"env": env} if hasattr(env, "state_dict") else {}
        self.extra_state = dict(extra_state)
        self.obs = torch.zeros(n, env.num_obs, device=self.device)
        """The observation the next action is taken on (N, num_obs), raw (a copy, not the env's view)."""
        self.iteration, self.total_env_steps, self.total_time_s = 0, 0, 0.0
        self._obs_ready, self._resumed_at, self._logger = False, None, None
        self._step_hooks: list = []
        self._value_stats: dict[str, torch.Tensor] = {}
        self._step_index = 0
        seed_everything(runner_cfg.seed + self.rank)
        if self.is_main:
            cfg_json = json.dumps({"ppo": config_to_dict(cfg), "runner": config_to_dict(runner_cfg),
                                   "world_size": self.world_size}, indent=2)
            atomic_write(self.run_dir / "config.json", lambda f: f.write(cfg_json.encode()))

    def add_step_hook(self, fn) -> None:
        """Call ``fn(env, step_index)`` after every env step of the collection, on rank 0 only
        (other ranks ignore the hook); the env's buffers then hold that step's results."""
        if self.is_main:
            self._step_hooks.append(fn)

    # ---------------------------------------------------------------- training
    def learn(self, num_iterations: int | None = None, time_budget_s: float | None = None) -> dict[str, Any]:
        """Train until self.iteration == num_iterations (a total, so a resumed run finishes
        the same plan; default runner_cfg.max_iterations) or time_budget_s of wall time has
        passed (on any rank). Checkpoints every save_interval and at the end. Returns the
        last iteration's metrics ({} when there was nothing to do)."""
        target = self.runner_cfg.max_iterations if num_iterations is None else int(num_iterations)
        if not self._obs_ready:
            self.obs.copy_(self.env.reset())
            self._obs_ready = True
        if self.is_main and self._logger is None:
            self._logger = RunLogger(self.run_dir, target, self.iteration, self.runner_cfg.tensorboard,
                                     self.runner_cfg.progress_bar,
                                     purge_step=None if self._resumed_at is None else self._resumed_at + 1)
        if self._logger is not None:
            self._logger.start_session(self.iteration, time_budget_s)
        start, metrics, saved_at, ran = time.monotonic(), {}, None, False
        while self.iteration < target:
            t0 = time.perf_counter()
            env_log = self._collect()
            t1 = time.perf_counter()
            losses = self.ppo.update(self.storage)
            t2 = time.perf_counter()
            self.iteration += 1
            ran = True
            metrics = self._metrics(env_log, losses, t1 - t0, t2 - t1)
            if self._logger is not None:
                self._logger.log(metrics)
            saved_at = None
            if self.iteration % self.runner_cfg.save_interval == 0:
                self.save()
                saved_at = self.iteration
            if time_budget_s is not None and distributed.any_rank(time.monotonic() - start >= time_budget_s,
                                                                  self.device):
                break
        if ran and saved_at != self.iteration:
            self.save()
        return metrics

    @torch.no_grad()
    def _collect(self) -> dict[str, torch.Tensor]:
        """One rollout of T steps into storage, returns computed. Returns the mean of every
        extras["log"] entry over the steps that reported it (a finite value; NaN for none)."""
        cfg, ac, env = self.cfg, self.actor_critic, self.env
        sync = distributed.sync_tensors_ if distributed.is_distributed() else None
        log_sums: dict[str, list] = {}
        for t in range(cfg.num_steps_per_env):
            self.normalizer.update(self.obs, sync)
            obs_n = self.normalizer(self.obs)
            actions, log_probs, mean, std = ac.act(obs_n)
            values = self._values(obs_n)
            obs, rewards, dones, extras = env.step(actions.clamp(-1.0, 1.0))
            for hook in self._step_hooks:
                hook(env, self._step_index)
            self._step_index += 1
            rewards = rewards.to(torch.float32)
            time_outs = extras.get("time_outs")
            stored = rewards if time_outs is None else bootstrap_time_outs(rewards, values, time_outs, cfg.gamma)
            self.storage.add(t, obs_n, actions, log_probs, values, mean, std, stored, dones.to(torch.float32))
            self.episodes.step(rewards, dones)
            self._accumulate_log(extras.get("log", {}), log_sums)
            self.obs.copy_(obs)
        last_values = self._values(self.normalizer(self.obs))
        self.storage.compute_returns(last_values, cfg.gamma, cfg.lam)
        self._value_stats = self._value_fit()
        if cfg.normalize_value:
            # The update fits the critic's raw output to normalized targets: fold this
            # rollout's returns into the stats, then express returns and old values with them.
            self.value_normalizer.update(self.storage.returns.reshape(-1, 1), sync)
            for buf in (self.storage.returns, self.storage.values):
                buf.copy_(self.value_normalizer(buf.reshape(-1, 1)).reshape(buf.shape))
        if hasattr(env, "scope_counters"):
            distributed.sync_tensors_(env.scope_counters())
            if hasattr(env, "on_scope_counters_synced"):
                env.on_scope_counters_synced()
        return {k: s / c for k, (s, c) in self._log_means(log_sums).items()}

    def _values(self, obs_n: torch.Tensor) -> torch.Tensor:
        """V(obs) in return units (N,): the critic's output, mapped back from normalized
        returns when ``normalize_value`` is on."""
        v = self.actor_critic.evaluate(obs_n)
        return self.value_normalizer.denormalize(v.unsqueeze(-1)).squeeze(-1) if self.cfg.normalize_value else v

    def _value_fit(self) -> dict[str, torch.Tensor]:
        """How well the rollout's values (return units) predicted its returns: the explained
        variance 1 - Var(returns - values) / Var(returns), and the mean return (0-dim tensors,
        read once per iteration with the other metrics)."""
        returns, values = self.storage.returns, self.storage.values
        var = returns.var()
        explained = 1.0 - (returns - values).var() / var.clamp(min=1e-12)
        return {"value_explained_variance": explained, "mean_return_target": returns.mean()}

    def _accumulate_log(self, log: dict, sums: dict) -> None:
        """Add one step's extras["log"] to the running sums, on the device (no host sync), as one
        stacked vector (a handful of kernel launches per step, not a few per key). NaN marks
        "nothing to report this step" (e.g. a success rate when no episode ended): such steps
        are left out of the mean."""
        if not log:
            return
        keys = tuple(log)
        vals = [v.detach().reshape(()) if isinstance(v, torch.Tensor) else torch.tensor(float(v)) for v in log.values()]
        vec = torch.stack([v.to(self.device) if v.device != self.device else v for v in vals]).to(torch.float64)
        entry = sums.setdefault(keys, [torch.zeros_like(vec), torch.zeros_like(vec)])
        entry[0].add_(torch.nan_to_num(vec, nan=0.0))
        entry[1].add_(torch.isfinite(vec).to(torch.float64))

    @staticmethod
    def _log_means(sums: dict) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """{key: (sum, count)} from the stacked sums (a key set that changed mid-rollout merges)."""
        out: dict[str, list] = {}
        for keys, (total, count) in sums.items():
            for i, k in enumerate(keys):
                acc = out.setdefault(k, [0.0, 0.0])
                acc[0] = acc[0] + total[i]
                acc[1] = acc[1] + count[i]
        return {k: (a, c) for k, (a, c) in out.items()}

    def _metrics(self, env_log: dict[str, torch.Tensor], losses: dict[str, float], collect_s: float,
                 learn_s: float) -> dict[str, Any]:
        steps = self.cfg.num_steps_per_env * self.env.num_envs * self.world_size
        self.total_env_steps += steps
        self.total_time_s += collect_s + learn_s
        keys = sorted(env_log)  # same keys on every rank (same env), so the reduce lines up
        if keys:
            buf = [torch.stack([env_log[k].reshape(()) for k in keys])]
            distributed.sync_tensors_(buf)
            env_values = (buf[0] / self.world_size).tolist()
        else:
            env_values = []
        m: dict[str, Any] = {"iteration": self.iteration, "env_steps": self.total_env_steps,
                             "time_s": self.total_time_s, "iteration_time_s": collect_s + learn_s,
                             "collection_time_s": collect_s, "learn_time_s": learn_s,
                             "env_steps_per_s": steps / max(collect_s + learn_s, 1e-9), **losses,
                             "action_std": float(self.actor_critic.action_std.detach().mean()), **self.episodes.summary(),
                             **{k: float(v) for k, v in self._value_stats.items()}}
        # the env's "success_rate" (else its first key naming success) is the run's success rate
        named = [k for k in keys if "success" in k.lower()]
        if named:
            m["success_rate"] = env_values[keys.index("success_rate" if "success_rate" in named else named[0])]
        m.update({f"env/{k}": v for k, v in zip(keys, env_values)})
        if self._resumed_at is not None and self.iteration == self._resumed_at + 1:
            m["resumed"] = 1.0  # the first iteration of a resumed run (its worlds were re-reset)
        return m

    # ---------------------------------------------------------------- checkpoints
    def save(self) -> Path | None:
        """Write checkpoints/model_<iteration>.pt and point `latest` at it (rank 0; every
        rank must call it, since per-rank state is gathered). Returns the path on rank 0."""
        mine = _to_cpu({"rng": capture_rng_state(), "obs": self.obs, "episodes": self.episodes.state_dict(),
                        "extra_state": {k: v.state_dict() for k, v in self.extra_state.items()}})
        per_rank = distributed.gather_to_main(mine)
        path = self._write_checkpoint(per_rank) if self.is_main else None
        distributed.barrier()  # on return the file exists for every rank (resume may follow)
        return path

    def _write_checkpoint(self, per_rank: list) -> Path:
        if self._logger is not None:
            self._logger.sync()
        payload = {
            "format_version": 1, "iteration": self.iteration, "total_env_steps": self.total_env_steps,
            "total_time_s": self.total_time_s, "world_size": self.world_size,
            "model": self.actor_critic.state_dict(), "normalizer": self.normalizer.state_dict(),
            "value_normalizer": self.value_normalizer.state_dict(),
            "ppo": self.ppo.state_dict(), "per_rank": per_rank,
            "metrics_lines": self._logger.lines if self._logger is not None else 0,
            "config": {"ppo": config_to_dict(self.cfg), "runner": config_to_dict(self.runner_cfg)},
        }
        name = f"model_{self.iteration:06d}.pt"
        path = save_checkpoint(self.checkpoint_dir / name, payload)
        write_latest(self.checkpoint_dir, name)
        keep = self.runner_cfg.keep_checkpoints
        if keep:
            for old in sorted(self.checkpoint_dir.glob("model_*.pt"))[:-keep]:
                old.unlink(missing_ok=True)
        return path

    def resume(self, checkpoint: str | Path | None = None) -> int:
        """Load the checkpoint (default: run_dir's `latest`) on every rank and continue the
        same run: weights, optimizer, rate, normalizer, extra state, RNG streams, the last
        observation and episode sums of this rank; metrics.jsonl is cut back to the lines it
        had at the checkpoint. With a different world size (or reset_env_on_resume) the env
        is reset and RNGs re-seeded instead. Returns the iteration resumed at."""
        path = Path(checkpoint) if checkpoint is not None else latest_checkpoint(self.checkpoint_dir)
        if path is None:
            raise CheckpointError(f"{self.checkpoint_dir}: no `latest` checkpoint to resume from")
        ckpt = load_checkpoint(path, map_location="cpu")  # load_state_dict moves to the device
        trained = bool(ckpt.get("config", {}).get("ppo", {}).get("normalize_value", False))
        if trained != self.cfg.normalize_value:  # the critic's output would change meaning
            raise CheckpointError(f"{path}: its critic was trained with normalize_value={trained}; resume it with "
                                  f"the same setting (this run has normalize_value={self.cfg.normalize_value})")
        w = ckpt.get("model", {}).get("actor.0.weight")
        if w is not None and w.shape[1] != self.env.num_obs:  # e.g. trained before the observation layout changed
            raise CheckpointError(f"{path}: its policy takes {w.shape[1]} observations, this env makes "
                                  f"{self.env.num_obs} (another observation layout: train a new run)")
        self.actor_critic.load_state_dict(ckpt["model"])
        self.normalizer.load_state_dict(ckpt["normalizer"])
        if "value_normalizer" in ckpt:
            self.value_normalizer.load_state_dict(ckpt["value_normalizer"])
        try:
            self.ppo.load_state_dict(ckpt["ppo"])
        except ValueError as e:
            raise CheckpointError(f"{path}: {e}") from e
        self.iteration, self.total_env_steps = int(ckpt["iteration"]), int(ckpt["total_env_steps"])
        self.total_time_s = float(ckpt["total_time_s"])
        per_rank = ckpt["per_rank"]
        exact = len(per_rank) == self.world_size and not self.runner_cfg.reset_env_on_resume
        mine = per_rank[self.rank] if len(per_rank) == self.world_size else per_rank[0]
        for name, obj in self.extra_state.items():
            if name not in mine["extra_state"]:
                raise CheckpointError(f"{path}: no extra state {name!r} (has {sorted(mine['extra_state'])})")
            try:
                obj.load_state_dict(mine["extra_state"][name])
            except ValueError as e:  # e.g. scopes of another corpus, or of an older format
                raise CheckpointError(f"{path}: {name}: {e}") from e
        if exact:
            self.obs.copy_(mine["obs"])
            self.episodes.load_state_dict(mine["episodes"])
            restore_rng_state(mine["rng"])
        else:
            seed_everything(self.runner_cfg.seed + self.rank + 7919 * self.iteration)
            self.obs.copy_(self.env.reset())
        self._obs_ready = True
        if self.is_main:
            if self._logger is not None:
                self._logger.close()
                self._logger = None
            truncate_lines(self.run_dir / METRICS_FILE, int(ckpt["metrics_lines"]))
        self._resumed_at = self.iteration
        distributed.barrier()
        return self.iteration

    def inference_policy(self) -> InferencePolicy:
        """Raw obs -> deterministic clipped action module (shares weights with training)."""
        return InferencePolicy(self.normalizer, self.actor_critic)

    def close(self) -> None:
        if self._logger is not None:
            self._logger.close()
            self._logger = None
