"""How cost grows with the corpus: device memory, build time and env-step time of the training
env over corpora of N sequences (the reference bank and every per-sequence array live on the device).

For each N of ``--sizes`` (default 36 400 4000) the training env (``dexplore-train``'s
``make_env`` on a ``TrainConfig``: the defaults or ``--preset``, one object per world as training
deals them, ``--worlds`` worlds, default the config's) is built over a corpus of N sequences,
stepped, and freed before the next N is built. The corpus for N comes from ``--corpus`` (default
the bundled one), split ``--split`` (default train), whose first ``--base`` sequences (0: all)
form the base of K sequences:

- N <= K: the base's first N sequences;
- N > K: the base repeated (``4000 = the 400-sequence corpus x10``), each copy renamed
  (``NAME~copy3``) so that it is a distinct bank entry; the build is refused unless the bank
  then holds N sequences.

Each row reports, exactly from the arrays' shapes and dtypes: the reference bank's device bytes
(``ReferenceBank.arrays``), and every other per-sequence device array of the env (its copies of
the bank's root and object poses and start frames, the start-state cache, the RSE scopes); the
device memory in use after the build and after the timed steps (on CUDA: Warp's mempool, torch's
allocator, and the card's used memory, total - free, with the mempool's release threshold at 0
so freed blocks go back; on the CPU: the process RSS); the build time; and the env-step time:
the median over ``--steps`` single steps (actions from a fixed random tensor, each step timed
between device syncs, after 3 warm-up steps that capture the env's CUDA graph), with
env-steps/s = worlds / median. Prints a table and writes JSON (``--out``).

    python experiments/bench_corpus_scale.py --device cuda:0 --corpus corpora/large --split all \\
        --base 400 --sizes 36 400 4000 --out bench_corpus_scale.json
    python experiments/bench_corpus_scale.py --device cpu --worlds 2 --sizes 4 8 --base 4 --steps 2 \\
        --out /tmp/bcs.json                                   # smoke check
"""

from __future__ import annotations

import dataclasses
import gc
import json
import math
import resource
import statistics
import time
from pathlib import Path

import numpy as np
import torch
import warp as wp

wp.config.log_level = wp.LOG_WARNING

from dexplore.assets import load_hand  # noqa: E402
from dexplore.cli.errors import CliParser, fail  # noqa: E402
from dexplore.cli.train import make_env  # noqa: E402
from dexplore.data.corpus import Corpus, load_corpus  # noqa: E402
from dexplore.learn.train_config import TrainConfig, load_preset  # noqa: E402

PROG = "bench_corpus_scale.py"

_ENV_BANK_COPIES = ("ref_root", "ref_obj", "startable", "ref_joint_q")
"""The env's own device copies of bank data, (S, F, ...) (``ref_joint_q``: the strict task only)."""


def array_bytes(a: wp.array) -> int:
    """Bytes of ``a``'s elements (size x dtype size): what its device allocation holds."""
    return int(a.size) * wp.types.type_size_in_bytes(a.dtype)


def bank_bytes(bank) -> dict[str, int]:
    """Device bytes of each of the reference bank's arrays (``dexplore_kernels.ReferenceArrays``)."""
    return {f.name: array_bytes(getattr(bank.arrays, f.name)) for f in dataclasses.fields(bank.arrays)}


def per_sequence_bytes(env) -> dict[str, int]:
    """Device bytes of the env's other per-sequence arrays, by group: its copies of bank data,
    the start-state cache (``cache_*``, (S x scale bins, F, ...)) and the RSE scopes ((S, F, ...))."""
    arrays = lambda obj: {k: v for k, v in vars(obj).items() if isinstance(v, wp.array)}
    env_arrays, s = arrays(env), len(env.bank.names)
    return {
        "env_bank_copies": sum(array_bytes(env_arrays[k]) for k in _ENV_BANK_COPIES if k in env_arrays),
        "start_cache": sum(array_bytes(v) for k, v in env_arrays.items()  # not cache_bin, the worlds' bins
                           if k.startswith("cache_") and v.ndim >= 2 and v.shape[0] == s * env.cache_bins),
        "scopes": sum(array_bytes(v) for v in arrays(env.scopes).values() if v.ndim >= 2 and v.shape[0] == s),
    }


def corpus_of_size(base: Corpus, n: int) -> tuple[Corpus, str, int]:
    """(a corpus of ``n`` sequences from ``base``, how it was made, copies of the base used)."""
    k = len(base)
    if n <= k:
        return Corpus(base.references[:n], base.splits[:n], base.info), f"the first {n} of the {k}-sequence base", 1
    copies = math.ceil(n / k)
    refs, splits = [], []
    for c in range(copies):
        for r, s in zip(base.references, base.splits):
            if len(refs) == n:
                break
            refs.append(r if c == 0 else dataclasses.replace(r, name=f"{r.name}~copy{c}"))
            splits.append(s)
    rest = n - (copies - 1) * k
    how = (f"{n} = the {k}-sequence base x{n // k}" if n % k == 0
           else f"{n} = the {k}-sequence base x{copies - 1} + its first {rest}") + ", each copy a distinct bank entry"
    return Corpus(tuple(refs), tuple(splits), base.info), how, copies


def _sync(device: str) -> None:
    wp.synchronize_device(device)
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def _rss_bytes() -> int:
    """The process's resident set now (Linux /proc), else its peak (getrusage)."""
    try:
        return int(Path("/proc/self/statm").read_text().split()[1]) * resource.getpagesize()
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def memory(device: str) -> dict[str, int]:
    """Memory in use now: on CUDA Warp's mempool, torch's allocator and the card (total - free);
    on the CPU the process RSS."""
    _sync(device)
    if not device.startswith("cuda"):
        return {"process_rss_bytes": _rss_bytes()}
    d = wp.get_device(device)
    out = {"device_used_bytes": int(d.total_memory - d.free_memory),
           "torch_allocated_bytes": int(torch.cuda.memory_allocated(d.ordinal))}
    if wp.is_mempool_enabled(d):
        out["warp_mempool_bytes"] = int(wp.get_mempool_used_mem_current(d))
    return out


def step_times(env, steps: int) -> list[float]:
    """Seconds of each of ``steps`` env steps (fixed random actions), each timed between device
    syncs, after 3 untimed warm-up steps (the first captures the env's CUDA graph)."""
    gen = torch.Generator(device=env.device).manual_seed(0)
    acts = torch.rand(16, env.num_envs, env.num_actions, device=env.device, generator=gen) * 2 - 1
    times = []
    with torch.no_grad():
        for i in range(3):
            env.step(acts[i % 16])
        for i in range(steps):
            _sync(env.device)
            t0 = time.perf_counter()
            env.step(acts[i % 16])
            _sync(env.device)
            times.append(time.perf_counter() - t0)
    return times


def measure(cfg: TrainConfig, hand, base: Corpus, n: int, steps: int) -> dict:
    """One row: build the env over an ``n``-sequence corpus, count its arrays, step it."""
    corpus, how, copies = corpus_of_size(base, n)
    device = cfg.env.device
    before = memory(device)
    t0 = time.perf_counter()
    env = make_env(cfg, corpus, hand)
    _sync(device)
    build = time.perf_counter() - t0
    if len(env.bank.names) != n or env.bank.arrays.keypoints.shape[0] != n:
        fail(PROG, f"the bank holds {len(env.bank.names)} sequences for a corpus of {n} ({how}): copies were merged")
    built = memory(device)
    bank = bank_bytes(env.bank)
    other = per_sequence_bytes(env)
    times = step_times(env, steps)
    after = memory(device)
    med = statistics.median(times)
    row = {
        "device": wp.get_device(device).name, "hand": hand.name, "worlds": env.num_envs, "sequences": n,
        "corpus_made_as": how, "base_copies": copies, "objects": len(env.objects),
        "frames_max": env.bank.frames_max, "cache_scale_bins": env.cache_bins,
        "cuda_graph": env._graph is not None,
        "bank_bytes": sum(bank.values()), "bank_bytes_by_array": bank,
        "per_sequence_bytes_by_group": other, "per_sequence_bytes": sum(bank.values()) + sum(other.values()),
        "memory_before_build": before, "memory_after_build": built, "memory_after_steps": after,
        "build_s": build, "steps": steps, "step_s_median": med, "step_s_all": times,
        "env_steps_per_s": env.num_envs / med,
    }
    del env
    gc.collect()
    if device.startswith("cuda"):
        torch.cuda.empty_cache()
    _sync(device)
    return row


def _mib(b: int | None) -> str:
    return "-" if b is None else f"{b / 2**20:,.1f}"


def main(argv: list[str] | None = None) -> None:
    p = CliParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--sizes", type=int, nargs="+", default=[36, 400, 4000], help="corpus sizes N [sequences]")
    p.add_argument("--corpus", default=None, help="corpus folder (default: the bundled one)")
    p.add_argument("--split", default="train", choices=("train", "test", "unseen_objects", "all"))
    p.add_argument("--base", type=int, default=0, help="the base: the split's first K sequences (0: all)")
    p.add_argument("--preset", default=None, help="dexplore-train preset the env is built from (default: none)")
    p.add_argument("--worlds", type=int, default=0, help="world count (0: the config's)")
    p.add_argument("--steps", type=int, default=100, help="timed env steps per size")
    p.add_argument("--out", default="bench_corpus_scale.json")
    a = p.parse_args(argv)
    if min(a.sizes) < 1 or a.base < 0 or a.worlds < 0 or a.steps < 1:
        fail(PROG, "--sizes and --steps must be >= 1, --base and --worlds >= 0")
    try:  # load_preset and load_corpus name the file and the problem
        cfg = load_preset(a.preset) if a.preset else TrainConfig()
        cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, device=a.device,
                                                               world_count=a.worlds or cfg.env.world_count)).validate()
        base = load_corpus(a.corpus).split(a.split)
    except (OSError, ValueError) as e:
        fail(PROG, str(e))
    if a.base:
        if a.base > len(base):
            fail(PROG, f"--base {a.base}: the {a.split!r} split holds {len(base)} sequences")
        base = Corpus(base.references[:a.base], base.splits[:a.base], base.info)
    if len(base) == 0:
        fail(PROG, f"the corpus has no {a.split!r} sequences")
    wp.init()
    if a.device.startswith("cuda") and wp.is_mempool_enabled(a.device):
        wp.set_mempool_release_threshold(a.device, 0)  # freed blocks go back: total - free follows the live arrays
    hand = load_hand(cfg.env.hand)
    source = str(a.corpus or "the bundled corpus")
    print(f"{PROG}: {hand.name}, {cfg.env.world_count} worlds on {a.device}; base: {len(base)} sequences of "
          f"the {a.split!r} split of {source}", flush=True)
    rows = []
    for n in a.sizes:
        r = measure(cfg, hand, base, n, a.steps)
        r.update(corpus=source, split=a.split)
        rows.append(r)
        print(f"N={n} ({r['corpus_made_as']}): bank {_mib(r['bank_bytes'])} MiB, per-sequence arrays "
              f"{_mib(r['per_sequence_bytes'])} MiB, build {r['build_s']:.1f} s, step {1e3 * r['step_s_median']:.2f} ms",
              flush=True)
    with open(a.out, "w") as f:
        json.dump(rows, f, indent=1)
    cuda = a.device.startswith("cuda")
    mem_key, mem_name = ("device_used_bytes", "card used") if cuda else ("process_rss_bytes", "RSS")
    print(f"\n{'device':<28} {'worlds':>6} {'N':>6} {'objects':>7} {'F':>5} {'bank MiB':>9} {'per-seq MiB':>11} "
          f"{'warp MiB':>9} {mem_name + ' MiB':>13} {'build s':>8} {'step ms':>8} {'env-steps/s':>12}")
    for r in rows:
        m = r["memory_after_steps"]
        print(f"{r['device']:<28} {r['worlds']:>6} {r['sequences']:>6} {r['objects']:>7} {r['frames_max']:>5} "
              f"{_mib(r['bank_bytes']):>9} {_mib(r['per_sequence_bytes']):>11} {_mib(m.get('warp_mempool_bytes')):>9} "
              f"{_mib(m.get(mem_key)):>13} {r['build_s']:>8.1f} {1e3 * r['step_s_median']:>8.2f} "
              f"{r['env_steps_per_s']:>12,.0f}")
    print("(memory after the timed steps; warp: Warp's mempool in use, CUDA only)")
    print(f"(wrote {a.out})")


if __name__ == "__main__":
    main()
