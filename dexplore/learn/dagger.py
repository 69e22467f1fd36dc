"""`DaggerTrainer`: DAgger distillation of a state teacher into the vision student.

Every step of a rollout, in one env step: the teacher labels the state (its deterministic action
from the privileged observation); the student acts from what it sees (its prior's latent with the
episode's fixed eps, proprioception, the point cloud and the episode's goals); each world executes
the teacher's action with probability ``DaggerConfig.teacher_mix(iteration)`` (falling to 0)
and the student's otherwise. After ``num_steps_per_env`` steps, the student is regressed onto the
teacher's labels with the encoder (`StudentPolicy.forward_train`) and the loss of
`dexplore.learn.distill_loss` (reconstruction + beta * KL, beta from `BetaSchedule`).

The env is the teacher's training env (same resets, scopes-off evaluation envelopes, start cache,
randomization); eps is drawn per world at every reset. After every rollout its counts are folded
in as the PPO runner does, so the prioritized start frames and ADR follow the student's
failures, while the envelopes stay at their initial values (``ReferenceScopes.hold_envelopes``). The run folder holds
``distill_config.json``, ``teacher_task.json`` (the task it ran), ``metrics.jsonl``,
``tensorboard/`` and ``checkpoints/model_<iteration>.pt`` + ``latest``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import torch

import dexplore_kernels as dk
from dexplore.learn.checkpoint import (atomic_write, capture_rng_state, latest_checkpoint, load_checkpoint,
                                       restore_rng_state, save_checkpoint, write_latest)
from dexplore.learn.distill_config import DistillConfig, distill_config_to_json
from dexplore.learn.distill_loss import BetaSchedule, distill_loss
from dexplore.learn.errors import CheckpointError, LearnConfigError
from dexplore.learn.logger import METRICS_FILE, RunLogger, truncate_lines
from dexplore.learn.runner import seed_everything
from dexplore.learn.student import StudentPolicy

__all__ = ["DaggerTrainer", "STUDENT_KIND", "student_dims", "check_dims", "check_observation_version"]

STUDENT_KIND = "dexplore-student"
"""``kind`` of a student checkpoint (a teacher checkpoint has none)."""


def student_dims(sobs, env) -> dict:
    """The input and output sizes a student of this env and observation has (checkpoints keep
    them; a student is refused by an env that makes other sizes)."""
    return {"hand": env.hand.name, "observation_version": int(dk.STUDENT_OBS_VERSION),
            "proprio_dim": int(sobs.proprio_dim), "priv_dim": int(env.num_obs),
            "goal_dims": {k: int(v) for k, v in sobs.goal_dims.items()}, "action_dim": int(env.num_actions),
            "num_points": int(sobs.num_points), "history": int(sobs.cfg.history),
            "horizons": [int(h) for h in env.cfg.horizons]}


def check_observation_version(source, saved: dict) -> None:
    """CheckpointError naming ``source`` when the student's ``saved`` dims record another
    observation version than ``dexplore_kernels.STUDENT_OBS_VERSION`` (none recorded: version 1)."""
    version = saved.get("observation_version", 1)
    if version != dk.STUDENT_OBS_VERSION:
        raise CheckpointError(f"{source}: the student was distilled on student observation version {version!r}, this "
                              f"dexplore makes version {dk.STUDENT_OBS_VERSION} (its inputs meant other things: "
                              f"distill it again)")


def check_dims(source, saved: dict, want: dict) -> None:
    """CheckpointError naming ``source`` and the observation version or first size that differs."""
    check_observation_version(source, saved)
    for key in ("hand", "proprio_dim", "priv_dim", "goal_dims", "action_dim", "num_points", "history", "horizons"):
        if saved.get(key) != want[key]:
            raise CheckpointError(f"{source}: the student was distilled for {key} {saved.get(key)!r}, this env makes "
                                  f"{want[key]!r} (another hand or observation layout)")


class DaggerTrainer:
    """See the module docstring. ``teacher``: the teacher's `InferencePolicy` module (raw obs ->
    clipped action, with its ``normalizer``); ``sobs``: the env's `StudentObservation`."""

    def __init__(self, env, sobs, teacher, cfg: DistillConfig, run_dir: str | Path):
        self.env, self.sobs, self.teacher, self.cfg = env, sobs, teacher, cfg.validate()
        env.scopes.hold_envelopes = True
        dc = cfg.dagger
        self.run_dir = Path(run_dir)
        self.checkpoint_dir = self.run_dir / "checkpoints"
        self.device = torch.device(env.device)
        n, t = int(env.num_envs), dc.num_steps_per_env
        if (n * t) % dc.num_mini_batches:
            raise LearnConfigError(f"DaggerConfig.num_mini_batches={dc.num_mini_batches} must divide "
                                   f"num_steps_per_env * world_count = {t} * {n}")
        torch.manual_seed(cfg.seed)
        self.dims = student_dims(sobs, env)
        self.student = StudentPolicy(cfg.student, self.dims["proprio_dim"], self.dims["priv_dim"],
                                     self.dims["goal_dims"], self.dims["action_dim"]).to(self.device)
        self.optimizer = torch.optim.Adam(self.student.parameters(), lr=dc.learning_rate)
        self.beta = BetaSchedule(start=dc.beta_start, end=dc.beta_end, ramp=dc.beta_ramp_iterations)
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(cfg.seed + 17)
        self.eps = self.student.sample_eps(n, generator=self.generator).to(self.device)
        """Each world's latent noise (N, latent_dim), fixed for its episode."""
        self.teacher_acted = torch.zeros(n, dtype=torch.bool, device=self.device)
        """Whether the teacher executed any step of the world's current episode."""
        self._alloc_storage(n, t)
        self.iteration, self.total_env_steps, self.total_time_s = 0, 0, 0.0
        self._logger, self._resumed_at, self._ready = None, None, False
        seed_everything(cfg.seed)

    def _alloc_storage(self, n: int, t: int) -> None:
        s, d = self.sobs, self.dims
        z = lambda *shape, dtype=torch.float32: torch.zeros((t, n, *shape), dtype=dtype, device=self.device)
        self.buf = {"proprio": z(d["proprio_dim"]), "points": z(d["num_points"], 3),
                    "point_mask": z(d["num_points"], dtype=torch.bool), "priv": z(d["priv_dim"]),
                    "goal_mask": z(len(s.goal_dims), dtype=torch.bool), "eps": z(self.eps.shape[1]),
                    "teacher_action": z(d["action_dim"])}
        for g, size in d["goal_dims"].items():
            self.buf[f"goal/{g}"] = z(size)

    # ------------------------------------------------------------------ training
    def learn(self, num_iterations: int, time_budget_s: float | None = None) -> dict[str, Any]:
        """Run DAgger iterations until ``self.iteration == num_iterations`` (a total) or the time
        budget [s] is spent; checkpoints every ``save_interval`` and at the end. Returns the last
        iteration's metrics."""
        cfg = self.cfg
        if not self._ready:
            self.env.reset()
            self.sobs.reset()
            self._ready = True
        if self._logger is None:
            self._logger = RunLogger(self.run_dir, num_iterations, self.iteration, cfg.tensorboard, cfg.progress_bar,
                                     purge_step=None if self._resumed_at is None else self._resumed_at + 1)
        self._logger.start_session(self.iteration, time_budget_s)
        start, metrics, saved_at, ran = time.monotonic(), {}, None, False
        while self.iteration < num_iterations:
            t0 = time.perf_counter()
            roll = self._collect()
            self.env.on_scope_counters_synced()  # start weights and ADR from this rollout's counts
            t1 = time.perf_counter()
            losses = self._update()
            t2 = time.perf_counter()
            self.iteration += 1
            ran = True
            metrics = self._metrics(roll, losses, t1 - t0, t2 - t1)
            self._logger.log(metrics)
            saved_at = None
            if self.iteration % cfg.save_interval == 0:
                self.save()
                saved_at = self.iteration
            if time_budget_s is not None and time.monotonic() - start >= time_budget_s:
                break
        if ran and saved_at != self.iteration:
            self.save()
        return metrics

    def _student_inputs(self, src: dict, idx=None):
        pick = (lambda x: x) if idx is None else (lambda x: x[idx])
        goals = {g: pick(src[f"goal/{g}"]) for g in self.dims["goal_dims"]}
        return pick(src["proprio"]), pick(src["points"]), pick(src["point_mask"]), goals, pick(src["goal_mask"])

    @torch.no_grad()
    def _collect(self) -> dict[str, torch.Tensor]:
        """One rollout of ``num_steps_per_env`` steps into the buffers. Returns summed episode
        counts (ended, succeeded, student-only ended, student-only succeeded) and the teacher's
        executed share."""
        env, s, b = self.env, self.sobs, self.buf
        mix = self.cfg.dagger.teacher_mix(self.iteration)
        counts = torch.zeros(5, dtype=torch.float64, device=self.device)
        obs = env._t_obs
        for t in range(self.cfg.dagger.num_steps_per_env):
            b["proprio"][t].copy_(s.proprio)
            b["points"][t].copy_(s.points)
            b["point_mask"][t].copy_(s.point_mask)
            b["goal_mask"][t].copy_(s.goal_mask)
            for g in self.dims["goal_dims"]:
                b[f"goal/{g}"][t].copy_(s.goals[g])
            b["eps"][t].copy_(self.eps)
            b["priv"][t].copy_(obs)  # raw: the student's encoder normalizes its own inputs
            teacher_action = self.teacher(obs)
            b["teacher_action"][t].copy_(teacher_action)
            student_action = self.student.act(*self._student_inputs(b, t), self.eps).clamp(-1.0, 1.0)
            use_teacher = torch.rand(env.num_envs, generator=self.generator, device=self.device) < mix
            self.teacher_acted |= use_teacher
            action = torch.where(use_teacher[:, None], teacher_action, student_action)
            obs, _, done, extras = env.step(action)
            s.update()
            fresh = self.student.sample_eps(env.num_envs, generator=self.generator).to(self.device)
            self.eps.copy_(torch.where(done[:, None], fresh, self.eps))
            won = extras["time_outs"] & done
            alone = done & ~self.teacher_acted
            counts += torch.stack([done.sum(), won.sum(), alone.sum(), (won & alone).sum(),
                                   use_teacher.sum()]).to(torch.float64)
            self.teacher_acted &= ~done
        return {"counts": counts, "mix": mix}

    def _update(self) -> dict[str, float]:
        dc, b = self.cfg.dagger, self.buf
        flat = {k: v.reshape(-1, *v.shape[2:]) for k, v in b.items()}
        total = flat["proprio"].shape[0]
        size = total // dc.num_mini_batches
        beta = float(self.beta(self.iteration))
        sums: dict[str, float] = {}
        batches = 0
        # every goal group's true values, masked or not, so a group's statistics do not depend on
        # how often it was given
        self.student.update_normalizers(flat["proprio"], flat["priv"],
                                        {g: flat[f"goal/{g}"] for g in self.dims["goal_dims"]})
        self.student.train()
        for _ in range(dc.num_learning_epochs):
            perm = torch.randperm(total, generator=self.generator, device=self.device)
            for k in range(dc.num_mini_batches):
                idx = perm[k * size:(k + 1) * size]
                action, kl = self.student.forward_train(*self._student_inputs(flat, idx), flat["priv"][idx],
                                                        flat["eps"][idx])
                loss, info = distill_loss(action, flat["teacher_action"][idx], kl, beta)
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(self.student.parameters(), dc.max_grad_norm)
                self.optimizer.step()
                for key in ("loss", "reconstruction", "kl"):
                    sums[key] = sums.get(key, 0.0) + float(info[key])
                batches += 1
        self.student.eval()
        out = {f"loss/{k}": v / batches for k, v in sums.items()}
        out["beta"] = beta
        return out

    def _metrics(self, roll: dict, losses: dict, collect_s: float, learn_s: float) -> dict[str, Any]:
        steps = self.cfg.dagger.num_steps_per_env * self.env.num_envs
        self.total_env_steps += steps
        self.total_time_s += collect_s + learn_s
        ended, won, alone, alone_won, taught = roll["counts"].tolist()
        nan = float("nan")
        return {"iteration": self.iteration, "env_steps": self.total_env_steps, "time_s": self.total_time_s,
                "iteration_time_s": collect_s + learn_s, "collection_time_s": collect_s, "learn_time_s": learn_s,
                "env_steps_per_s": steps / max(collect_s + learn_s, 1e-9), **losses,
                "teacher_mix": roll["mix"], "teacher_step_share": taught / steps,
                "success_rate": won / ended if ended else nan,
                "student_success_rate": alone_won / alone if alone else nan,
                "episodes_ended": ended, "student_episodes_ended": alone}

    # ------------------------------------------------------------------ checkpoints
    def save(self) -> Path:
        """Write checkpoints/model_<iteration>.pt atomically and point ``latest`` at it."""
        self._logger.sync()
        payload = {"format_version": 1, "kind": STUDENT_KIND, "iteration": self.iteration,
                   "total_env_steps": self.total_env_steps, "total_time_s": self.total_time_s,
                   "student": self.student.state_dict(), "student_spec": self.student.spec(),
                   "dims": self.dims, "optimizer": self.optimizer.state_dict(),
                   "rng": capture_rng_state(), "generator": self.generator.get_state(),
                   "eps": self.eps.cpu(), "teacher_acted": self.teacher_acted.cpu(),
                   "env": self.env.state_dict(), "metrics_lines": self._logger.lines,
                   "config": json.loads(distill_config_to_json(self.cfg))}
        name = f"model_{self.iteration:06d}.pt"
        path = save_checkpoint(self.checkpoint_dir / name, payload)
        write_latest(self.checkpoint_dir, name)
        if self.cfg.keep_checkpoints:
            for old in sorted(self.checkpoint_dir.glob("model_*.pt"))[:-self.cfg.keep_checkpoints]:
                old.unlink(missing_ok=True)
        return path

    def resume(self) -> int:
        """Load the run's latest checkpoint: student, optimizer, iteration, RNG streams, eps, the
        env's scopes and start cache; metrics.jsonl is cut back to the checkpoint's lines. The
        env's worlds are reset (as a resumed dexplore-train run's are: the physics state is not
        kept). Returns the iteration resumed at."""
        path = latest_checkpoint(self.checkpoint_dir)
        if path is None:
            raise CheckpointError(f"{self.checkpoint_dir}: no `latest` checkpoint to resume from")
        ck = load_checkpoint(path, map_location="cpu")
        if ck.get("kind") != STUDENT_KIND:
            raise CheckpointError(f"{path}: not a dexplore-distill checkpoint")
        check_dims(path, ck["dims"], self.dims)
        try:
            self.student.load_state_dict(ck["student"])
            self.optimizer.load_state_dict(ck["optimizer"])
            self.env.load_state_dict(ck["env"])
        except (RuntimeError, ValueError, KeyError) as e:
            raise CheckpointError(f"{path}: {' '.join(str(e).split())[:300]}") from None
        self.iteration, self.total_env_steps = int(ck["iteration"]), int(ck["total_env_steps"])
        self.total_time_s = float(ck["total_time_s"])
        restore_rng_state(ck["rng"])
        self.generator.set_state(ck["generator"])
        self.eps.copy_(ck["eps"])
        self.teacher_acted.zero_()  # the worlds restart their episodes below
        self.env.reset()
        self.sobs.reset()
        self._ready = True
        if self._logger is not None:
            self._logger.close()
            self._logger = None
        truncate_lines(self.run_dir / METRICS_FILE, int(ck["metrics_lines"]))
        self._resumed_at = self.iteration
        return self.iteration

    def close(self) -> None:
        if self._logger is not None:
            self._logger.close()
            self._logger = None


def write_run_files(run_dir: Path, cfg: DistillConfig, task_cfg_json: str) -> None:
    """The run's resolved distillation config and the task it runs (the teacher's, with this
    run's world count, device and seed), written atomically."""
    atomic_write(Path(run_dir) / "distill_config.json", lambda f: f.write(distill_config_to_json(cfg).encode()))
    atomic_write(Path(run_dir) / "teacher_task.json", lambda f: f.write(task_cfg_json.encode()))
