"""Peak contact and constraint counts of a training rollout, to size MuJoCo Warp's buffers.

Builds the training env (the bundled corpus' train split, Inspire by default), steps it
``--steps`` times with random actions or a trained policy's (``--policy RUN``, as
``bench_train.py`` takes it; ``--policy-warmup`` untimed steps first), and records after every
physics substep each world's contacts and constraint rows and the contact pool's total
(`dexplore.sim.peak_counts.PeakCounter`). Writes the measurement as JSON; pass it back as
``--sim capacity_file=FILE`` (``capacity_margin`` head-room, default 25 %) to size
``nconmax`` / ``njmax`` from it. Example::

    python experiments/measure_capacity.py --device cuda:0 --worlds 4096 --policy RUN --out peaks.json
    python experiments/bench_train.py --device cuda:0 --policy RUN --sim capacity_file=peaks.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch
import warp as wp

wp.config.log_level = wp.LOG_WARNING

from dexplore.assets import load_hand  # noqa: E402
from dexplore.data.corpus import load_corpus  # noqa: E402
from dexplore.env import DexploreEnv, EnvConfig  # noqa: E402
from dexplore.sim.config import SET_BY_CALLER, SimConfig, SimConfigError, parse_overrides  # noqa: E402
from dexplore.sim.peak_counts import PeakCounter  # noqa: E402


def measure_peaks(env, steps: int, action=None, seed: int = 0) -> dict:
    """Peaks over ``steps`` env steps (`PeakCounter.summary`) with actions uniform in [-1, 1]
    (seeded) or ``action()``'s. Attaches the counter to the world's substeps and detaches it
    after (the env's CUDA graph is captured again with it inside, and again without it after)."""
    counter = PeakCounter(env.world.solver)
    env.world.substep_probe = counter
    env._graph = None  # re-capture with the probe inside
    gen = torch.Generator(device=env.device).manual_seed(seed)
    try:
        with torch.no_grad():
            for _ in range(steps):
                a = action() if action is not None else \
                    torch.rand(env.num_envs, env.num_actions, device=env.device, generator=gen) * 2 - 1
                env.step(a)
        wp.synchronize_device(env.device)
        return counter.summary()
    finally:
        env.world.substep_probe = None
        env._graph = None


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--worlds", type=int, default=4096)
    p.add_argument("--hand", default="inspire")
    p.add_argument("--substeps", type=int, default=4)
    p.add_argument("--steps", type=int, default=200, help="measured env steps")
    p.add_argument("--sim", nargs="*", default=[], metavar="KEY=VALUE", help="SimConfig overrides")
    p.add_argument("--policy", default=None, metavar="RUN", help="a trained run or checkpoint (bench_train.py's)")
    p.add_argument("--policy-warmup", type=int, default=50)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="peaks.json")
    a = p.parse_args(argv)
    if a.policy is not None and not Path(a.policy).exists():
        raise SystemExit(f"measure_capacity.py: --policy {a.policy}: no such run folder or checkpoint")
    try:
        overrides = parse_overrides(a.sim, fixed=SET_BY_CALLER + ("substeps",))
        SimConfig(world_count=1, substeps=a.substeps, **overrides).validate()
    except SimConfigError as e:
        raise SystemExit(f"measure_capacity.py: {e}") from None
    trained = None
    if a.policy is not None:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from bench_train import TrainedPolicy

        trained = TrainedPolicy(a.policy, a.device)
    env = DexploreEnv(load_hand(a.hand), load_corpus().split("train"),
                      EnvConfig(hand=a.hand, world_count=a.worlds, device=a.device, seed=a.seed),
                      SimConfig(world_count=a.worlds, substeps=a.substeps, **overrides))
    env.reset()
    action = None
    if trained is not None:
        trained.bind(env)
        action = trained.action
        with torch.no_grad():
            for _ in range(a.policy_warmup):
                env.step(action())
    t0 = time.perf_counter()
    peaks = measure_peaks(env, a.steps, action, a.seed)
    peaks.update({"hand": a.hand, "substeps": a.substeps, "steps": a.steps, "sim_overrides": overrides,
                  "device": wp.get_device(a.device).name, "wall_s": time.perf_counter() - t0,
                  "policy": None if trained is None else {"checkpoint": trained.path, "iteration": trained.iteration,
                                                          "warmup_steps": a.policy_warmup}})
    Path(a.out).write_text(json.dumps(peaks, indent=1))
    print(f"{a.hand} N={a.worlds}: contacts {peaks['peak_contacts_total']} in the pool of {peaks['naconmax']} "
          f"({peaks['peak_contacts_total'] / a.worlds:.1f} per world, nconmax {peaks['nconmax']}; one world at most "
          f"{peaks['peak_contacts_per_world']}), constraint rows per world at most {peaks['peak_constraints_per_world']} "
          f"of njmax {peaks['njmax']}, broad-phase pairs {peaks['peak_collision_pairs_total']}"
          f"{'  OVERFLOW' if peaks['overflow'] else ''} -> {a.out}")


if __name__ == "__main__":
    main()
