"""Multi-process training helpers (torchrun + torch.distributed). Every function is a no-op
(or the single-process answer) when torch.distributed is not initialized, so the learner
calls them unconditionally. Collectives must be called by all ranks in the same order."""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from typing import Any

import torch
import torch.distributed as dist
from torch import nn


def is_distributed() -> bool:
    return dist.is_available() and dist.is_initialized()


def rank() -> int:
    return dist.get_rank() if is_distributed() else 0


def world_size() -> int:
    return dist.get_world_size() if is_distributed() else 1


def init_from_env(device: str = "cuda") -> bool:
    """Initialize the process group when launched by torchrun (WORLD_SIZE > 1): NCCL for a
    CUDA device (and set this rank's device to LOCAL_RANK), gloo for CPU. Returns whether
    this is a distributed run. Call before creating the env."""
    if int(os.environ.get("WORLD_SIZE", "1")) <= 1 or is_distributed():
        return is_distributed()
    cuda = str(device).startswith("cuda")
    if cuda:
        torch.cuda.set_device(int(os.environ.get("LOCAL_RANK", "0")))
    dist.init_process_group(backend="nccl" if cuda else "gloo")
    return True


def sync_tensors_(tensors: Sequence[torch.Tensor]) -> None:
    """Sum-reduce tensors in place across ranks (one flat all-reduce per dtype and device).
    The interface the env and the normalizer use for counters; pass increments since the
    last sync, not running totals (a total would be multiplied by world_size each time)."""
    if not is_distributed() or len(tensors) == 0:
        return
    groups: dict[tuple, list[torch.Tensor]] = {}
    for t in tensors:
        groups.setdefault((t.dtype, t.device), []).append(t)
    for group in groups.values():
        flat = torch.cat([t.reshape(-1) for t in group])
        dist.all_reduce(flat, op=dist.ReduceOp.SUM)
        offset = 0
        for t in group:
            t.copy_(flat[offset:offset + t.numel()].view_as(t))
            offset += t.numel()


def mean_across_ranks(value: torch.Tensor) -> torch.Tensor:
    """The mean of a tensor over ranks (a new tensor; the value itself when single-process)."""
    if not is_distributed():
        return value
    buf = value.detach().clone()
    dist.all_reduce(buf, op=dist.ReduceOp.SUM)
    return buf / world_size()


def average_gradients_(params: Iterable[nn.Parameter]) -> None:
    """Replace every .grad by its mean over ranks: one all-reduce of the flattened grads.
    A missing grad counts as zeros so all ranks send buffers of the same size."""
    if not is_distributed():
        return
    params = list(params)
    for p in params:
        if p.grad is None:
            p.grad = torch.zeros_like(p)
    flat = torch.cat([p.grad.reshape(-1) for p in params])
    dist.all_reduce(flat, op=dist.ReduceOp.SUM)
    flat /= world_size()
    offset = 0
    for p in params:
        p.grad.copy_(flat[offset:offset + p.numel()].view_as(p))
        offset += p.numel()


def broadcast_module_(module: nn.Module, src: int = 0) -> None:
    """Copy parameters and buffers of rank src into every rank's module."""
    if not is_distributed():
        return
    for t in [*module.parameters(), *module.buffers()]:
        dist.broadcast(t.data, src=src)


def any_rank(flag: bool, device: str | torch.device = "cpu") -> bool:
    """True on every rank when flag is True on at least one (e.g. a time budget ran out)."""
    if not is_distributed():
        return flag
    t = torch.tensor([1.0 if flag else 0.0], device=device)
    sync_tensors_([t])
    return bool(t.item() > 0)


def barrier() -> None:
    if is_distributed():
        dist.barrier()


def shutdown() -> None:
    """Destroy the process group (a no-op when there is none). Call once per process at the
    end: a gloo or NCCL group left to interpreter finalization can abort the process there."""
    if is_distributed():
        dist.destroy_process_group()


def gather_to_main(obj: Any) -> list[Any] | None:
    """Every rank's obj (picklable, CPU tensors) in rank order on rank 0; None elsewhere."""
    if not is_distributed():
        return [obj]
    out: list[Any] | None = [None] * world_size() if rank() == 0 else None
    dist.gather_object(obj, out, dst=0)
    return out
