"""Runner checkpoints: exact resume (fresh objects), SIGKILL resume in a subprocess,
metrics.jsonl cut back to the checkpoint, pruning of old checkpoints."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import torch

from test_learn_toy_env import PointEnv
from dexplore.learn import OnPolicyRunner, PPOConfig, RunnerConfig
from dexplore.learn.checkpoint import latest_checkpoint, load_checkpoint

TESTS = Path(__file__).resolve().parent
SMALL = PPOConfig(num_steps_per_env=8, num_mini_batches=2, num_learning_epochs=2, actor_hidden_dims=(16, 16),
                  critic_hidden_dims=(16, 16))
TIMING = {"time_s", "iteration_time_s", "collection_time_s", "learn_time_s", "env_steps_per_s"}


def make_runner(run_dir, save_interval=2, step_sleep_s=0.0, keep=3, ppo: PPOConfig = SMALL) -> OnPolicyRunner:
    env = PointEnv(num_envs=16, seed=7, step_sleep_s=step_sleep_s)
    rcfg = RunnerConfig(seed=11, save_interval=save_interval, keep_checkpoints=keep, progress_bar=False,
                        tensorboard=False)
    return OnPolicyRunner(env, ppo, run_dir, rcfg)


def full_state(r: OnPolicyRunner) -> dict[str, torch.Tensor]:
    out = {f"model.{k}": v for k, v in r.actor_critic.state_dict().items()}
    out |= {f"norm.{k}": v for k, v in r.normalizer.state_dict().items()}
    out |= {f"value_norm.{k}": v for k, v in r.value_normalizer.state_dict().items()}
    out |= {f"env.{k}": v for k, v in r.env.state_dict().items()}
    for i, s in r.ppo.optimizer.state_dict()["state"].items():
        out |= {f"adam.{i}.{k}": v for k, v in s.items()}
    return out


def metrics(run_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


def assert_same_run(a: Path, ra: OnPolicyRunner, b: Path, rb: OnPolicyRunner):
    sa, sb = full_state(ra), full_state(rb)
    assert sa.keys() == sb.keys()
    for k in sa:
        assert torch.equal(sa[k], sb[k]), k
    assert ra.ppo.learning_rate == rb.ppo.learning_rate
    ma, mb = metrics(a), metrics(b)
    assert [m["iteration"] for m in mb] == list(range(1, len(ma) + 1))
    for x, y in zip(ma, mb):
        # the resumed run marks its first iteration after a resume ("resumed", for the plots)
        assert {k: v for k, v in x.items() if k not in TIMING} == {k: v for k, v in y.items()
                                                                   if k not in TIMING and k != "resumed"}
    assert not any("resumed" in m for m in ma) and any(m.get("resumed") == 1.0 for m in mb)


def test_resume_is_exact(tmp_path: Path):
    straight = make_runner(tmp_path / "a")
    straight.learn(6)
    half = make_runner(tmp_path / "b", save_interval=3)
    half.learn(3)
    half.learn(4)  # one iteration the checkpoint does not hold: resume must drop it
    half.close()
    resumed = make_runner(tmp_path / "b", save_interval=3)  # fresh model, env and RNGs
    assert resumed.resume(tmp_path / "b" / "checkpoints" / "model_000003.pt") == 3
    assert len(metrics(tmp_path / "b")) == 3
    resumed.learn(6)
    assert_same_run(tmp_path / "a", straight, tmp_path / "b", resumed)
    ck = load_checkpoint(latest_checkpoint(tmp_path / "b" / "checkpoints"))  # weights_only=True inside
    assert ck["iteration"] == 6 and ck["config"]["ppo"]["actor_hidden_dims"] == [16, 16]
    names = sorted(p.name for p in (tmp_path / "b" / "checkpoints").glob("model_*.pt"))
    assert names == ["model_000003.pt", "model_000004.pt", "model_000006.pt"]


def resumed_after_half(tmp_path: Path, ppo: PPOConfig) -> OnPolicyRunner:
    """Train 4 iterations straight and 2 + a resume + 2 from fresh objects; check the two runs
    are the same; return the resumed runner."""
    straight = make_runner(tmp_path / "a", ppo=ppo)
    straight.learn(4)
    half = make_runner(tmp_path / "b", ppo=ppo)
    half.learn(2)
    half.close()
    resumed = make_runner(tmp_path / "b", ppo=ppo)
    assert resumed.resume() == 2
    resumed.learn(4)
    assert_same_run(tmp_path / "a", straight, tmp_path / "b", resumed)
    return resumed


def test_resume_is_exact_with_a_fixed_std(tmp_path: Path):
    """learn_noise_std=False: the optimizer holds no log-std state, a resumed run matches the
    straight one, and the std is still the initial one at the end."""
    resumed = resumed_after_half(tmp_path, dataclasses.replace(SMALL, learn_noise_std=False, init_noise_std=0.3))
    assert torch.equal(resumed.actor_critic.log_std, torch.full((1,), 0.3).log())
    assert not resumed.actor_critic.log_std.requires_grad


def test_resume_is_exact_with_value_normalization(tmp_path: Path):
    resumed = resumed_after_half(tmp_path, dataclasses.replace(SMALL, normalize_value=True))
    assert float(resumed.value_normalizer.count) == 4 * 8 * 16  # every iteration's returns


SCRIPT = """
import sys; sys.path.insert(0, {tests!r})
from test_checkpoint_resume import make_runner
make_runner({run_dir!r}, step_sleep_s={sleep}).learn({total})
"""


def _run(run_dir: Path, sleep: float, total: int) -> subprocess.Popen:
    code = SCRIPT.format(tests=str(TESTS), run_dir=str(run_dir), sleep=sleep, total=total)
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_sigkill_then_resume_finishes_the_same_run(tmp_path: Path):
    total, run_dir = 40, tmp_path / "killed"
    proc = _run(run_dir, sleep=0.02, total=total)  # >= 0.16 s per iteration: far from done when killed
    pointer, log = run_dir / "checkpoints" / "latest", run_dir / "metrics.jsonl"

    def logged_past_checkpoint() -> bool:  # something after the checkpoint for resume to cut
        if not pointer.exists():
            return False
        ckpt = int(pointer.read_text().strip()[len("model_"):-len(".pt")])
        return len(log.read_text().splitlines()) > ckpt

    deadline = time.monotonic() + 60
    while not logged_past_checkpoint() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, proc.stdout.read()
    ckpt_iter = load_checkpoint(latest_checkpoint(run_dir / "checkpoints"))["iteration"]
    assert 2 <= ckpt_iter < total
    assert len(metrics(run_dir)) > ckpt_iter  # lines past the checkpoint, to be dropped
    resumed = make_runner(run_dir)  # a fresh process's worth of fresh objects
    assert resumed.resume() == ckpt_iter
    resumed.learn(total)
    straight = make_runner(tmp_path / "straight")
    straight.learn(total)
    assert_same_run(tmp_path / "straight", straight, run_dir, resumed)


def test_resume_refuses_a_checkpoint_of_another_observation_layout(tmp_path: Path):
    import pytest

    from dexplore.learn.errors import CheckpointError

    first = make_runner(tmp_path / "a", save_interval=1)
    first.learn(1)
    first.close()
    wider = make_runner(tmp_path / "a", save_interval=1)
    wider.env.num_obs = 3  # an env whose observation row grew since the checkpoint
    with pytest.raises(CheckpointError, match=r"model_000001.pt: its policy takes 2 observations, this env makes 3"):
        wider.resume()
