"""Benchmark the deployed state teacher's control step at batch 1, by part: the input checks,
the observation assembly (Warp kernels on the CPU: D against the object mesh, the observation
row) and the exported model (onnxruntime on the CPU; TorchScript on the CPU and, when there is
one, a CUDA GPU), with the paper's network (4 x 1024/1024/1024/512 ELU) unless --run is given.

    python experiments/bench_deploy.py --steps 300 --out bench_deploy.json
    python experiments/bench_deploy.py --run runs/inspire-rse-seed0 --threads 4

Prints mean, median and 99th percentile [ms] per part and backend, and writes JSON with the
machine's CPU core count.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import tempfile
from pathlib import Path

import numpy as np
import warp as wp

wp.config.log_level = wp.LOG_WARNING

import torch  # noqa: E402

from dexplore.assets import load_hand  # noqa: E402
from dexplore.data.corpus import load_run_corpus  # noqa: E402
from dexplore.deploy import Controller  # noqa: E402
from dexplore.deploy.export import export_run  # noqa: E402
from dexplore.deploy.sim_robot import SimulatedRobot  # noqa: E402
from dexplore.env.hand_points import observation_layout  # noqa: E402
from dexplore.learn.checkpoint import save_checkpoint, write_latest  # noqa: E402
from dexplore.learn.config import config_to_dict  # noqa: E402
from dexplore.learn.models import ActorCritic  # noqa: E402
from dexplore.learn.normalizer import EmpiricalNormalizer  # noqa: E402
from dexplore.learn.train_config import TrainConfig, config_to_json, load_preset  # noqa: E402

PARTS = ("check_s", "observe_s", "model_s", "total_s")


def paper_run(run_dir: Path) -> TrainConfig:
    """A run folder holding a random teacher of the paper's size (latency does not depend on the
    weights), on the quickstart task."""
    cfg = load_preset("quickstart")
    cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, device="cpu"),
                              ppo=dataclasses.replace(cfg.ppo, actor_hidden_dims=(1024, 1024, 1024, 512),
                                                      critic_hidden_dims=(1024, 1024, 1024, 512)))
    hand = load_hand(cfg.env.hand)
    layout = observation_layout(hand, cfg.env.horizons)
    num_obs = layout[-1][1] + layout[-1][2]
    ac = ActorCritic(num_obs, hand.num_actions, cfg.ppo.actor_hidden_dims, cfg.ppo.critic_hidden_dims, cfg.ppo.activation)
    (run_dir / "checkpoints").mkdir(parents=True)
    (run_dir / "train_config.json").write_text(config_to_json(cfg))
    save_checkpoint(run_dir / "checkpoints" / "model_000000.pt", {
        "format_version": 1, "iteration": 0, "model": ac.state_dict(),
        "normalizer": EmpiricalNormalizer(num_obs).state_dict(),
        "config": {"ppo": config_to_dict(cfg.ppo), "runner": config_to_dict(cfg.runner)}})
    write_latest(run_dir / "checkpoints", "model_000000.pt")
    return cfg


def time_controller(export_dir: Path, device: str, readings, goal, steps: int, warmup: int, threads: int) -> dict:
    ctl = Controller(export_dir, device=device, threads=threads)
    joint_q, wrist, sensing = readings
    dt = ctl.dt
    rows = []
    for i in range(warmup + steps):
        if ctl.finished or i == 0:
            k0 = i
            out = ctl.step(joint_q, wrist, goal=goal, t=0.0, privileged=sensing)
        else:
            out = ctl.step(joint_q, wrist, t=(i - k0) * dt, privileged=sensing)
        if i >= warmup:
            rows.append([out.timing[p] for p in PARTS[:3]])
    ms = np.asarray(rows) * 1e3
    ms = np.concatenate([ms, ms.sum(1, keepdims=True)], 1)
    return {p: {"mean_ms": float(ms[:, j].mean()), "median_ms": float(np.median(ms[:, j])),
                "p99_ms": float(np.percentile(ms[:, j], 99))} for j, p in enumerate(PARTS)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--run", type=Path, default=None, help="a run folder to export (default: a random paper-sized teacher)")
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--warmup", type=int, default=20)
    p.add_argument("--threads", type=int, default=0, help="onnxruntime intra-op threads (0: its default)")
    p.add_argument("--out", type=Path, default=None, help="JSON file of the results")
    a = p.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="bench_deploy."))
    run = a.run
    if run is None:
        run = tmp / "run"
        paper_run(run)
    exports = {fmt: export_run(run, fmt, tmp / f"export-{fmt}") for fmt in ("onnx", "torchscript")}
    manifest = json.loads((exports["onnx"] / "manifest.json").read_text())
    from dexplore.learn.train_config import config_from_json

    cfg = config_from_json((Path(manifest["source"]["run"]) / "train_config.json").read_text())
    corpus = load_run_corpus(cfg.corpus, cfg.references)
    ref = corpus.get(manifest["goals"]["sequences"][0]["name"])
    robot = SimulatedRobot(load_hand(cfg.env.hand), ref, cfg.sim)
    robot.reset()
    readings = robot.sense()
    backends = [("onnxruntime", "onnx", "cpu"), ("torchscript", "torchscript", "cpu")]
    if torch.cuda.is_available():
        backends.append(("torchscript", "torchscript", "cuda:0"))
    results = []
    for name, fmt, device in backends:
        r = time_controller(exports[fmt], device, readings, ref.name, a.steps, a.warmup, a.threads)
        results.append({"backend": name, "device": device, **r})
    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    info = {"cpu_cores": os.cpu_count(), "cpu": platform.processor() or platform.machine(), "gpu": gpu,
            "torch_threads": torch.get_num_threads(), "onnxruntime_threads": a.threads or "default",
            "actor_hidden_dims": cfg.ppo.actor_hidden_dims if a.run is None else None,
            "observation_size": manifest["observation"]["size"], "steps": a.steps, "batch": 1}
    print(f"teacher control step, batch 1, {info['cpu_cores']} CPU cores ({info['cpu']}), GPU: {gpu or 'none'}; "
          f"{a.steps} steps")
    print(f"{'backend':<12} {'device':<7} " + " ".join(f"{p[:-2]:>22}" for p in PARTS))
    print(f"{'':<12} {'':<7} " + " ".join(f"{'mean / med / p99 ms':>22}" for _ in PARTS))
    for r in results:
        cells = " ".join(f"{r[p]['mean_ms']:6.2f} /{r[p]['median_ms']:6.2f} /{r[p]['p99_ms']:6.2f}" for p in PARTS)
        print(f"{r['backend']:<12} {r['device']:<7} {cells}")
    if a.out:
        a.out.write_text(json.dumps({"machine": info, "results": results}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
