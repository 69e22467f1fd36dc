"""Package-level contracts of dexplore_kernels: no torch/newton import, zero-copy torch views,
wrappers that never allocate, and a CPU smoke run of the benchmark."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import warp as wp

import dexplore_kernels as dk

wp.config.log_level = wp.LOG_WARNING
REPO = Path(__file__).resolve().parents[1]


def test_import_pulls_in_neither_torch_nor_newton():
    code = ("import sys, dexplore_kernels, dexplore_kernels.surface, dexplore_kernels.observations, "
            "dexplore_kernels.contacts, dexplore_kernels.worlds, dexplore_kernels.frames; "
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('torch', 'newton')); print(bad)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


def test_torch_view_sees_kernel_writes_and_wrappers_do_not_allocate(monkeypatch):
    torch = pytest.importorskip("torch")
    out, out_qd = wp.zeros((1, 3), dtype=float), wp.zeros((1, 3), dtype=float)
    view = wp.to_torch(out)                   # made once, before the kernel runs
    assert view.data_ptr() == out.ptr
    made = []
    orig = wp.array.__init__

    def counting_init(self, *a, **kw):
        made.append(kw.get("shape"))
        orig(self, *a, **kw)

    q = wp.array(np.array([1.0, 2.0, 3.0], np.float32), dtype=float)
    index = wp.array(np.array([2, 0, 1], np.int32), dtype=wp.int32)
    monkeypatch.setattr(wp.array, "__init__", counting_init)
    dk.gather_joints(q, q, 3, 3, index, out, out_qd)
    dk.gather_joints(q, q, 3, 3, index, out, out_qd)
    monkeypatch.undo()
    assert made == []                         # no wp.array built inside the wrapper calls
    assert torch.equal(view, torch.tensor([[3.0, 1.0, 2.0]]))


def test_benchmark_cpu_smoke(tmp_path):
    sys.path.insert(0, str(REPO / "experiments"))
    try:
        import bench_kernels
    finally:
        sys.path.pop(0)
    out = tmp_path / "r.json"
    res = bench_kernels.main(["--device", "cpu", "--worlds", "4", "--replays", "1", "--surface-samples", "500",
                              "--oracle-subset", "4", "--out", str(out)])
    assert out.is_file()
    run = res["runs"][0]
    assert set(run["kernels_ms"]) >= {"surface_vectors", "compute_rewards", "all (one step)"}
    assert run["surface_vs_torch"]["warp_max_abs_err_m"] < 1e-5
