"""Screenshots of the viewer page in a real headless Chromium (software WebGL), for tests and
for the README figure."""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

__all__ = ["find_chromium", "screenshot"]

CHROMIUM_CANDIDATES = ("/usr/bin/chromium", "chromium", "chromium-browser", "google-chrome")


def find_chromium() -> str | None:
    """Path of a Chromium/Chrome executable, or None."""
    for name in CHROMIUM_CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    return None


def screenshot(url: str, path: str | Path, *, size: tuple[int, int] = (1280, 800),
               budget_ms: int = 12000, timeout_s: float = 120.0,
               chromium: str | None = None, attempts: int = 2) -> Path:
    """Open ``url`` in headless Chromium and save a PNG of the page after ``budget_ms`` of
    (virtual) time. WebGL runs on SwiftShader (CPU), so the three.js scene renders without a
    GPU. Headless Chromium now and then never reaches the virtual-time budget on a loaded
    machine: each of ``attempts`` tries gets ``timeout_s / attempts`` [s] before it is
    killed and retried. Raises RuntimeError when Chromium is missing or writes no file."""
    exe = chromium or find_chromium()
    if exe is None:
        raise RuntimeError("no Chromium found (apt-get install chromium)")
    path = Path(path).resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.unlink(missing_ok=True)
    why = ""
    for _ in range(max(1, attempts)):
        with tempfile.TemporaryDirectory(prefix="dexplore-chromium-") as profile:
            cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                   "--no-first-run", "--disable-background-networking", "--disable-component-update",
                   "--disable-sync", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                   f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}",
                   f"--virtual-time-budget={budget_ms}", f"--screenshot={path}", url]
            try:
                proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s / max(1, attempts))
                why = f"rc {proc.returncode}: {proc.stderr[-2000:]}"
            except subprocess.TimeoutExpired:
                why = f"timed out after {timeout_s / max(1, attempts):.0f} s"
        if path.is_file():
            return path
    raise RuntimeError(f"chromium wrote no screenshot ({why})")
