"""Shared by the two-rank tests (`torch.multiprocessing.spawn` workers)."""

from __future__ import annotations

import contextlib
import os
import sys

import torch.distributed as dist


@contextlib.contextmanager
def gloo_rank(rank: int, world_size: int, tmp: str):
    """One spawned rank's process group (gloo, a file store in ``tmp``) around the rank's work.

    A rank whose work raised destroys its group and re-raises: its error reaches `spawn` as
    before. A rank that finished waits for every rank, destroys the group and exits without
    interpreter finalization. At finalization gloo's worker threads can still hold work objects
    and abort the process ("terminate called without an active exception", SIGABRT; once in
    a CI run on 2026-12-14, not reproduced in 20 reruns; see pytorch/pytorch#179291), which would
    fail the test after every rank had done its work and written its results."""
    dist.init_process_group("gloo", init_method=f"file://{tmp}/pg", rank=rank, world_size=world_size)
    try:
        yield
    except BaseException:
        dist.destroy_process_group()
        raise
    dist.barrier()
    dist.destroy_process_group()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)
