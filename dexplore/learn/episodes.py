"""Per-env episode return/length bookkeeping on the device (no host sync per step)."""

from __future__ import annotations

import math

import torch

from dexplore.learn import distributed


class EpisodeStats:
    """Accumulates the running return and length of each env's episode, and the sums over
    the episodes that ended since the last `summary()`."""

    def __init__(self, num_envs: int, device: str | torch.device):
        self.cur_return = torch.zeros(num_envs, device=device)
        """Return so far of each env's current episode (N,) float32."""
        self.cur_length = torch.zeros(num_envs, device=device)
        """Steps so far of each env's current episode (N,) float32."""
        self._ended = torch.zeros(3, dtype=torch.float64, device=device)  # count, return sum, length sum
        self._reward_sum = torch.zeros(1, dtype=torch.float64, device=device)
        self._samples = 0
        self.last_return, self.last_length = math.nan, math.nan

    def step(self, rewards: torch.Tensor, dones: torch.Tensor) -> None:
        """Account one env step: rewards (N,) float, dones (N,) bool/float (time-outs included)."""
        done = dones.to(self.cur_return.dtype)
        self.cur_return += rewards
        self.cur_length += 1.0
        self._ended += torch.stack([done.sum(), (self.cur_return * done).sum(),
                                    (self.cur_length * done).sum()]).to(torch.float64)
        self._reward_sum += rewards.sum().to(torch.float64)
        self._samples += rewards.numel()
        self.cur_return *= 1.0 - done
        self.cur_length *= 1.0 - done

    def summary(self) -> dict[str, float]:
        """Means over all ranks since the last summary: mean_step_reward, and
        mean_episode_return / mean_episode_length of the episodes that ended (the previous
        values when none ended). Resets the sums. A collective under torch.distributed."""
        samples = torch.full((1,), float(self._samples), dtype=torch.float64, device=self._ended.device)
        buf = [torch.cat([self._ended, self._reward_sum, samples])]
        distributed.sync_tensors_(buf)
        count, ret, length, reward, samples = buf[0].tolist()
        if count > 0:
            self.last_return, self.last_length = ret / count, length / count
        self._ended.zero_()
        self._reward_sum.zero_()
        self._samples = 0
        return {"mean_step_reward": reward / max(samples, 1.0), "mean_episode_return": self.last_return,
                "mean_episode_length": self.last_length}

    def state_dict(self) -> dict:
        return {"cur_return": self.cur_return.cpu(), "cur_length": self.cur_length.cpu(),
                "last_return": self.last_return, "last_length": self.last_length}

    def load_state_dict(self, state: dict) -> None:
        self.cur_return.copy_(state["cur_return"])
        self.cur_length.copy_(state["cur_length"])
        self.last_return, self.last_length = float(state["last_return"]), float(state["last_length"])
