"""Benchmark of the vision student's forward passes (dexplore.learn.student) on random inputs.

    python experiments/bench_student.py --device cpu --batch 1 256 --points 512
    python experiments/bench_student.py --device cuda:0 --batch 1 4096 --cuda-graph --out student.json

Per batch size: the deployed act() (PointNet++, prior, decoder; no encoder) and the training
pass forward_train() with its backward, timed as the median over ``--replays`` calls after
``--warmup`` calls (on CUDA between synchronizes; with ``--cuda-graph`` act() is also captured in
one CUDA graph and replayed). Dimensions default to the Inspire hand's: the teacher's 689-wide
observation as priv, 12 actions, a 128-wide proprio row and wrist / fingertip / object goals at
four horizons. Prints one JSON line per batch and the parameter counts per part."""

from __future__ import annotations

import json
import statistics
import time

import torch

from dexplore.cli.errors import CliParser
from dexplore.learn.student import StudentConfig, StudentPolicy

GOALS = {"wrist": 36, "fingertips": 60, "object": 36}


def parameter_counts(model: StudentPolicy) -> dict[str, int]:
    """Trainable parameters per part and in all."""
    parts = {"pointnet": model.points, "prior": model.prior, "encoder": model.encoder, "decoder": model.decoder}
    out = {k: sum(p.numel() for p in m.parameters()) for k, m in parts.items()}
    out["goal_tokens"] = sum(p.numel() for p in model.goal_tokens.parameters())
    out["total"] = sum(p.numel() for p in model.parameters())
    out["act_path"] = out["total"] - out["encoder"]
    return out


def inputs(model: StudentPolicy, b: int, n: int, device: torch.device, valid_share: float = 0.8) -> dict:
    g = torch.Generator(device="cpu").manual_seed(b)
    x = {"proprio": torch.randn(b, model.proprio_dim, generator=g),
         "points": torch.rand(b, n, 3, generator=g) * 0.2,
         "point_mask": torch.rand(b, n, generator=g) < valid_share,
         "goals": {k: torch.randn(b, d, generator=g) for k, d in model.goal_dims.items()},
         "goal_mask": torch.rand(b, len(model.goal_dims), generator=g) < 0.5,
         "priv": torch.randn(b, model.priv_dim, generator=g),
         "eps": torch.randn(b, model.cfg.latent_dim, generator=g)}
    return {k: ({kk: vv.to(device) for kk, vv in v.items()} if isinstance(v, dict) else v.to(device))
            for k, v in x.items()}


def timed(fn, device: torch.device, warmup: int, replays: int) -> float:
    """Median wall time of fn() in ms."""
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    for _ in range(warmup):
        fn()
    sync()
    times = []
    for _ in range(replays):
        t = time.perf_counter()
        fn()
        sync()
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times)


def bench(model: StudentPolicy, b: int, n: int, device: torch.device, warmup: int, replays: int,
          cuda_graph: bool) -> dict:
    x = inputs(model, b, n, device)
    act_args = (x["proprio"], x["points"], x["point_mask"], x["goals"], x["goal_mask"], x["eps"])
    train_args = act_args[:5] + (x["priv"], x["eps"])
    row = {"batch": b, "points": n, "device": str(device)}
    with torch.inference_mode():
        row["act_ms"] = timed(lambda: model.act(*act_args), device, warmup, replays)
        row["pointnet_ms"] = timed(lambda: model.points(x["points"], x["point_mask"]), device, warmup, replays)

    def train_step():
        action, kl = model.forward_train(*train_args)
        (action.square().sum() + kl.sum()).backward()

    row["train_fwd_bwd_ms"] = timed(train_step, device, max(1, warmup // 2), max(1, replays // 2))
    model.zero_grad(set_to_none=True)
    if cuda_graph and device.type == "cuda":
        stream = torch.cuda.Stream()
        stream.wait_stream(torch.cuda.current_stream())
        with torch.inference_mode(), torch.cuda.stream(stream):
            for _ in range(3):
                model.act(*act_args)
        torch.cuda.current_stream().wait_stream(stream)
        graph = torch.cuda.CUDAGraph()
        with torch.inference_mode(), torch.cuda.graph(graph):
            out = model.act(*act_args)
        with torch.inference_mode():
            ref = model.act(*act_args)
        graph.replay()
        torch.cuda.synchronize()
        row["graph_matches_eager"] = bool(torch.allclose(out, ref, atol=1e-5))
        row["act_graph_ms"] = timed(graph.replay, device, warmup, replays)
    if device.type == "cuda":
        row["peak_mem_gib"] = torch.cuda.max_memory_allocated(device) / 2**30
    return row


def main(argv: list[str] | None = None) -> list[dict]:
    p = CliParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--batch", type=int, nargs="+", default=[1, 256])
    p.add_argument("--points", type=int, default=512, help="N point slots per cloud (80%% valid)")
    p.add_argument("--proprio-dim", type=int, default=128)
    p.add_argument("--priv-dim", type=int, default=689)
    p.add_argument("--action-dim", type=int, default=12)
    p.add_argument("--warmup", type=int, default=3)
    p.add_argument("--replays", type=int, default=10)
    p.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: torch's default)")
    p.add_argument("--cuda-graph", action="store_true", help="also time act() captured in a CUDA graph")
    p.add_argument("--out", default=None, help="write the rows and parameter counts to this JSON file")
    args = p.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    torch.manual_seed(0)
    model = StudentPolicy(StudentConfig(), args.proprio_dim, args.priv_dim, GOALS, args.action_dim).to(device)
    counts = parameter_counts(model)
    print(json.dumps({"parameters": counts}))
    rows = []
    for b in args.batch:
        rows.append(bench(model, b, args.points, device, args.warmup, args.replays, args.cuda_graph))
        print(json.dumps(rows[-1]))
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"parameters": counts, "rows": rows}, f, indent=1)
    return rows


if __name__ == "__main__":
    main()
