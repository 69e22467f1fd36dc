"""Progress lines of the long steps: Warp kernel compilation and CoACD."""

from __future__ import annotations

import logging
import os
import subprocess
import sys

import trimesh

from dexplore.assets import convex
from dexplore.sim.progress import progress_on_stderr

_COMPILE = """
import warp as wp
from dexplore.sim.progress import KernelCompileProgress, show_progress

show_progress("probe")

@wp.kernel
def twice(a: wp.array(dtype=float)):
    i = wp.tid()
    a[i] = 2.0 * a[i]

with KernelCompileProgress(poll_s=0.02, quiet_s=0.2) as watch:
    a = wp.ones(4, dtype=float, device="cpu")
    wp.launch(twice, dim=4, inputs=[a], device="cpu")
    wp.synchronize()
print("sum", float(a.numpy().sum()), "modules", watch.total_modules)
"""


def _run(cache) -> subprocess.CompletedProcess:
    script = cache.parent / "probe.py"  # a file: Warp reads a kernel's source through inspect
    script.write_text(_COMPILE)
    env = dict(os.environ, WARP_CACHE_PATH=str(cache))
    return subprocess.run([sys.executable, str(script)], env=env, capture_output=True, text=True,
                          check=True, timeout=600)


def test_kernel_compilation_is_announced_once_per_cache(tmp_path):
    tmp_path = tmp_path / "cache"
    first = _run(tmp_path)
    assert "sum 8.0 modules 1" in first.stdout
    lines = [x for x in first.stderr.splitlines() if x.startswith("probe: ")]
    assert lines[0] == f"probe: compiling Warp kernels (first run only, cached in {tmp_path / os.listdir(tmp_path)[0]})..."
    assert lines[-1].startswith("probe: compiled 1 kernel modules in ") and lines[-1].endswith(" s")
    again = _run(tmp_path)  # the module now comes from the cache: no word
    assert "sum 8.0 modules 0" in again.stdout
    assert not [x for x in again.stderr.splitlines() if x.startswith("probe: ")]


def test_coacd_says_what_it_decomposes_and_how_long_it_took(tmp_path, capsys, monkeypatch):
    root = logging.getLogger("dexplore")  # as in a plain Python session: nothing shows INFO
    monkeypatch.setattr(root, "handlers", [])
    monkeypatch.setattr(root, "level", logging.NOTSET)
    box = trimesh.creation.box(extents=(0.031, 0.047, 0.029))
    calls = convex.COACD_CALLS
    convex.convex_decompose(box, max_hulls=4, cache_dir=tmp_path, name="probe-box.obj")
    assert convex.COACD_CALLS == calls + 1
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("dexplore: CoACD: decomposing probe-box.obj into at most 4 convex hulls; "
                             "this may take minutes") and str(tmp_path) in err[0]
    assert err[-1].startswith("dexplore: CoACD: probe-box.obj: 1 convex hulls in ")
    convex.convex_decompose(box, max_hulls=4, cache_dir=tmp_path, name="probe-box.obj")
    assert capsys.readouterr().err == "", "a cache hit is silent"

    # A command showing progress gets the same lines under its own name, and only while it runs.
    other = trimesh.creation.box(extents=(0.033, 0.047, 0.029))
    with progress_on_stderr("probe"):
        convex.convex_decompose(other, max_hulls=4, cache_dir=tmp_path, name="other.obj")
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("probe: CoACD: decomposing other.obj") and err[-1].startswith("probe: CoACD: other.obj: ")
    assert root.handlers == [] and root.level == logging.NOTSET
