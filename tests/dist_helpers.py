"""Shared by the two-rank tests (`torch.multiprocessing.spawn` workers)."""

from __future__ import annotations

import os
import sys

import torch.distributed as dist


def end_rank() -> None:
    """Leave a spawned rank once its results are on disk: wait for every rank, destroy the
    group, and exit without interpreter finalization. At finalization gloo's worker threads can
    still hold work objects and abort the process ("terminate called without an active
    exception", SIGABRT; once in session 21's CI run, not reproduced in 20 reruns; see
    pytorch/pytorch#179291), which would fail the test after every rank had done its work. A
    rank that raised never gets here: its error reaches `spawn` as before."""
    dist.barrier()
    dist.destroy_process_group()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)
