"""A 1-D point-reaching VecEnv for the learner tests (not the thing under test), plus a
check of its own contract. Imported by the other test_learn* / test_ppo* files."""

from __future__ import annotations

import time

import torch

# The CI box has 2 cores shared with other jobs; torch's intra-op threads then contend
# and small-MLP training runs 20x slower.
torch.set_num_threads(1)

EPISODE_LENGTH = 20


class PointEnv:
    """N points on a line. obs (N, 2) = (pos, target - pos); action (N, 1) in [-1, 1] moves
    the point by 0.2 * action; reward 1 - |target - pos| per step; terminate (done, not a
    time-out) when |pos| > 1.5; time-out after EPISODE_LENGTH steps; auto-reset. Like the
    real env, obs and reward are buffers overwritten in place every step. Its own RNG and
    state go through state_dict, so a resumed run continues exactly. scope_counters():
    per-step-index counts of "out of scope" (distance > 0.5) increments, the way the RSE
    env will hand its counters over."""

    num_obs, num_actions = 2, 1

    def __init__(self, num_envs: int = 16, seed: int = 0, step_sleep_s: float = 0.0, device: str = "cpu"):
        self.num_envs, self.step_sleep_s, self.device = num_envs, step_sleep_s, device
        self.gen = torch.Generator(device=device).manual_seed(seed)
        z = lambda *shape, **kw: torch.zeros(*shape, device=device, **kw)  # noqa: E731
        self.pos, self.target, self.t = z(num_envs), z(num_envs), z(num_envs, dtype=torch.long)
        self._obs, self._reward = z(num_envs, 2), z(num_envs)
        self.pending_out = z(EPISODE_LENGTH)  # since the last sync
        self.out_counts = z(EPISODE_LENGTH)  # merged over ranks
        self.local_out = z(EPISODE_LENGTH)  # this rank only, for the distributed test
        self.max_abs_action = z(())  # the learner must clip to [-1, 1]

    def _reset_where(self, mask: torch.Tensor) -> None:
        # masked, not indexed: no host sync, so a GPU run times the learner, not the toy
        shape = (self.num_envs,)
        self.target.copy_(torch.where(mask, torch.rand(shape, generator=self.gen, device=self.device) * 2 - 1,
                                      self.target))
        self.pos.copy_(torch.where(mask, torch.rand(shape, generator=self.gen, device=self.device) - 0.5, self.pos))
        self.t.masked_fill_(mask, 0)

    def _write_obs(self) -> torch.Tensor:
        self._obs[:, 0] = self.pos
        self._obs[:, 1] = self.target - self.pos
        return self._obs

    def reset(self) -> torch.Tensor:
        self._reset_where(torch.ones(self.num_envs, dtype=torch.bool, device=self.device))
        return self._write_obs()

    def step(self, actions: torch.Tensor):
        if self.step_sleep_s:
            time.sleep(self.step_sleep_s)
        assert actions.shape == (self.num_envs, 1)
        self.max_abs_action = torch.maximum(self.max_abs_action, actions.abs().max())
        self.pos += 0.2 * actions[:, 0]
        self.t += 1
        dist = (self.target - self.pos).abs()
        self._reward[:] = 1.0 - dist
        failed = self.pos.abs() > 1.5
        time_outs = (self.t >= EPISODE_LENGTH) & ~failed
        done = failed | time_outs
        out = dist > 0.5
        self.pending_out.index_add_(0, (self.t - 1).clamp(max=EPISODE_LENGTH - 1), out.to(self.pending_out.dtype))
        log = {"distance": dist.mean(), "success": ((dist < 0.1) & time_outs).float().sum()
               / time_outs.float().sum().clamp(min=1.0), "fail_rate": failed.float().mean()}
        self._reset_where(done)
        return self._write_obs(), self._reward, done, {"time_outs": time_outs, "log": log}

    def scope_counters(self) -> list[torch.Tensor]:
        self.local_out += self.pending_out
        return [self.pending_out]

    def on_scope_counters_synced(self) -> None:
        self.out_counts += self.pending_out
        self.pending_out.zero_()

    def state_dict(self) -> dict:
        return {"pos": self.pos.clone(), "target": self.target.clone(), "t": self.t.clone(),
                "gen": self.gen.get_state(), "out_counts": self.out_counts.clone(), "local_out": self.local_out.clone()}

    def load_state_dict(self, state: dict) -> None:
        self.pos.copy_(state["pos"])
        self.target.copy_(state["target"])
        self.t.copy_(state["t"])
        self.gen.set_state(state["gen"].cpu())
        self.out_counts.copy_(state["out_counts"])
        self.local_out.copy_(state["local_out"])
        self._write_obs()


def test_point_env_contract():
    env = PointEnv(num_envs=4)
    obs = env.reset()
    assert obs.shape == (4, 2)
    # Moving right for 20 steps from |pos| <= 0.5 reaches pos > 1.5 (fail) after at most
    # 10 steps from the farthest start, 5 from the nearest: every env fails before the time-out.
    failed_any = torch.zeros(4, dtype=torch.bool)
    for _ in range(EPISODE_LENGTH):
        obs2, rew, done, extras = env.step(torch.ones(4, 1))
        assert obs2 is obs  # the env reuses its buffers, as the real one does
        failed_any |= done & ~extras["time_outs"]
    assert bool(failed_any.all())
    counters = env.scope_counters()
    assert counters[0] is env.pending_out and float(counters[0].sum()) > 0
    before = counters[0].clone()
    env.on_scope_counters_synced()
    assert torch.equal(env.out_counts, before) and float(env.pending_out.sum()) == 0
