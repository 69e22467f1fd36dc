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

import json
import sys
import time
from pathlib import Path

import torch
import warp as wp

wp.config.log_level = wp.LOG_WARNING

from dexplore.assets import load_hand  # noqa: E402
from dexplore.cli.errors import CliParser  # noqa: E402
from dexplore.sim.peak_counts import PeakCounter  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_train import add_env_arguments, build_env, policy_record, policy_warm_up, read_env_arguments  # noqa: E402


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
    p = CliParser(description=__doc__.splitlines()[0])
    add_env_arguments(p)
    p.add_argument("--worlds", type=int, default=4096)
    p.add_argument("--steps", type=int, default=200, help="measured env steps")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="peaks.json")
    a = p.parse_args(argv)
    overrides, trained = read_env_arguments(a, "measure_capacity.py")
    env = build_env(load_hand(a.hand), a, a.worlds, overrides, seed=a.seed)
    env.reset()
    action = policy_warm_up(env, trained, a.policy_warmup)
    t0 = time.perf_counter()
    peaks = measure_peaks(env, a.steps, action, a.seed)
    peaks.update({"hand": a.hand, "substeps": a.substeps, "steps": a.steps, "sim_overrides": overrides,
                  "device": wp.get_device(a.device).name, "wall_s": time.perf_counter() - t0,
                  "policy": policy_record(trained, a.policy_warmup)})
    Path(a.out).write_text(json.dumps(peaks, indent=1))
    print(f"{a.hand} N={a.worlds}: contacts {peaks['peak_contacts_total']} in the pool of {peaks['naconmax']} "
          f"({peaks['peak_contacts_total'] / a.worlds:.1f} per world, nconmax {peaks['nconmax']}; one world at most "
          f"{peaks['peak_contacts_per_world']}), constraint rows per world at most {peaks['peak_constraints_per_world']} "
          f"of njmax {peaks['njmax']}, broad-phase pairs {peaks['peak_collision_pairs_total']}"
          f"{'  OVERFLOW' if peaks['overflow'] else ''} -> {a.out}")


if __name__ == "__main__":
    main()
