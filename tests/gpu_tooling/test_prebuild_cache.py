"""experiments/gpu/prebuild_cache.py: a CPU run of a script also leaves the sm_90 cubin of every
Warp module it loaded, laid out as Warp's own cache (compiled by NVRTC, no GPU needed)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import warp as wp

REPO = Path(__file__).resolve().parents[2]


def test_prebuild_writes_cubins_for_loaded_modules(tmp_path):
    wp.init()
    from warp._src import context as ctx

    if not getattr(ctx.runtime, "nvrtc_supported_archs", None) or 90 not in ctx.runtime.nvrtc_supported_archs:
        pytest.skip("this Warp build has no NVRTC for sm_90")
    script = tmp_path / "tiny.py"
    script.write_text(textwrap.dedent('''
        import numpy as np
        import warp as wp

        @wp.kernel
        def double(a: wp.array(dtype=float), b: wp.array(dtype=float)):
            i = wp.tid()
            b[i] = 2.0 * a[i]

        a = wp.array(np.arange(4, dtype=np.float32), device="cpu")
        b = wp.zeros(4, dtype=float, device="cpu")
        wp.launch(double, dim=4, inputs=[a], outputs=[b], device="cpu")
        wp.launch(double, dim=4, inputs=[a], outputs=[b], device="cpu", block_dim=64)
        assert b.numpy().tolist() == [0.0, 2.0, 4.0, 6.0]
    '''))
    out = tmp_path / "cache"
    env = {**os.environ, "WARP_CACHE_PATH": str(tmp_path / "cpu_cache")}
    r = subprocess.run([sys.executable, str(REPO / "experiments/gpu/prebuild_cache.py"), "--out", str(out), "--",
                        str(script)], capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr
    assert "modules compiled 2" in r.stderr  # the default block size and the 64-thread variant
    cubins = sorted(out.glob(f"{wp.config.version}/*/*.sm90.cubin"))
    assert len(cubins) == 2, cubins
    for c in cubins:
        assert c.stat().st_size > 0 and list(c.parent.glob("*.meta"))
