"""Cost of ``dexplore-train --viewer`` on training speed.

Builds the quickstart training env and runner (preset ``quickstart``: Inspire, 8 worlds,
16 steps per iteration) and runs PPO iterations alternately without and with a
:class:`dexplore.viewer.LiveViewer` step hook (``--every``-th step, ``--worlds`` worlds,
its publish thread running; no browser attached), in ``--rounds`` interleaved pairs so that
drift of a shared machine hits both sides alike. Prints env-steps/s both ways, the ratio and
the time spent in the hook per recorded step; writes JSON. Example::

    python experiments/bench_viewer.py --device cpu --out experiments/results/bench_viewer_cpu.json
"""

from __future__ import annotations

import dataclasses
import json
import socket
import tempfile
import time
from pathlib import Path

import warp as wp

wp.config.log_level = wp.LOG_WARNING

from dexplore.assets import load_hand  # noqa: E402
from dexplore.cli.errors import CliParser  # noqa: E402
from dexplore.data.corpus import load_run_corpus  # noqa: E402
from dexplore.cli.train import make_env  # noqa: E402
from dexplore.learn.train_config import load_preset  # noqa: E402
from dexplore.learn import OnPolicyRunner  # noqa: E402
from dexplore.viewer import LiveViewer  # noqa: E402


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main(argv=None) -> dict:
    p = CliParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--world-count", type=int, default=0, help="0: the preset's")
    p.add_argument("--iterations", type=int, default=3, help="PPO iterations per measurement")
    p.add_argument("--rounds", type=int, default=3, help="interleaved (without, with) pairs")
    p.add_argument("--every", type=int, default=2)
    p.add_argument("--worlds", type=int, default=4)
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args(argv)

    cfg = load_preset("quickstart")
    env_cfg = dataclasses.replace(cfg.env, device=a.device, world_count=a.world_count or cfg.env.world_count)
    cfg = dataclasses.replace(cfg, env=env_cfg).validate()
    hand = load_hand(cfg.env.hand)
    env = make_env(cfg, load_run_corpus(cfg.corpus, cfg.references).subset(cfg.split, cfg.max_sequences), hand)
    run_dir = Path(tempfile.mkdtemp(prefix="bench_viewer_"))
    runner_cfg = dataclasses.replace(cfg.runner, tensorboard=False, progress_bar=False, save_interval=10**6)
    runner = OnPolicyRunner(env, cfg.ppo, run_dir, runner_cfg)
    live = LiveViewer(env, port=free_port(), worlds=a.worlds, every=a.every)
    state = {"on": False}
    runner.add_step_hook(lambda e, i: live.on_step(e, i) if state["on"] else None)
    steps_per_it = cfg.ppo.num_steps_per_env * env.num_envs

    def measure(on: bool) -> float:
        state["on"] = on
        wp.synchronize_device(env.device)
        t0 = time.perf_counter()
        for _ in range(a.iterations):      # learn()'s loop body, without its checkpoint at the end
            runner._collect()
            runner.ppo.update(runner.storage)
        wp.synchronize_device(env.device)
        return a.iterations * steps_per_it / (time.perf_counter() - t0)

    runner.obs.copy_(env.reset())
    try:
        measure(True)                      # warm-up: kernels, viewer recorder, first publish
        live.record_seconds, live.recorded_steps = 0.0, 0
        off, on = [], []
        for _ in range(a.rounds):
            off.append(measure(False))
            on.append(measure(True))
        per_record_ms = 1e3 * live.record_seconds / max(live.recorded_steps, 1)
        frames_shown = live.viewer.rollouts[0].frame_count if live.viewer.rollouts else 0
    finally:
        live.close()
        runner.close()
    mean = lambda xs: sum(xs) / len(xs)
    result = {"device": a.device, "device_name": wp.get_device(a.device).name, "worlds": env.num_envs,
              "steps_per_iteration": cfg.ppo.num_steps_per_env, "iterations_per_measurement": a.iterations,
              "rounds": a.rounds, "viewer_every": a.every, "viewer_worlds": a.worlds,
              "env_steps_per_s_without": mean(off), "env_steps_per_s_with": mean(on),
              "ratio_with_over_without": mean(on) / mean(off), "runs_without": off, "runs_with": on,
              "hook_ms_per_recorded_step": per_record_ms, "frames_shown": frames_shown}
    print(f"bench_viewer ({a.device}, {env.num_envs} worlds, viewer: {a.worlds} worlds every {a.every}th step): "
          f"{mean(off):.0f} env-steps/s without, {mean(on):.0f} with, ratio {result['ratio_with_over_without']:.3f}; "
          f"hook {per_record_ms:.2f} ms per recorded step", flush=True)
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
