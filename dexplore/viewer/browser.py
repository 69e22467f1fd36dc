"""Screenshots of the viewer page in a real headless Chromium (software WebGL), for tests and
for the README figure."""

from __future__ import annotations

import base64
import json
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
import urllib.request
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
    """Open ``url`` in headless Chromium, let the page run for ``budget_ms`` of real time, and
    save a PNG of it. WebGL runs on SwiftShader (CPU), so the three.js scene renders without a
    GPU. The picture is taken over the DevTools protocol (``Page.captureScreenshot``) rather
    than with ``--screenshot``/``--virtual-time-budget``, which on a loaded machine now and then
    never returned. Each of ``attempts`` tries gets ``timeout_s / attempts`` [s]. Raises
    RuntimeError when Chromium is missing or no picture could be taken."""
    exe = chromium or find_chromium()
    if exe is None:
        raise RuntimeError("no Chromium found (apt-get install chromium)")
    path = Path(path).resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.unlink(missing_ok=True)
    why = ""
    per_try = timeout_s / max(1, attempts)
    for _ in range(max(1, attempts)):
        # ignore_cleanup_errors: a Chromium helper that outlived the kill below may still be
        # writing the profile; a leftover temp folder is better than an exception in the caller
        with tempfile.TemporaryDirectory(prefix="dexplore-chromium-", ignore_cleanup_errors=True) as profile:
            port = _free_port()
            cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                   "--no-first-run", "--disable-background-networking", "--disable-component-update",
                   "--disable-sync", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                   f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}",
                   f"--remote-debugging-port={port}", "--remote-allow-origins=*", url]
            # its own process group, so that the kill below reaches the renderer and GPU helpers too
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
            try:
                png = _capture(port, size, budget_ms / 1000.0, time.monotonic() + per_try)
                path.write_bytes(png)
                return path
            except Exception as e:  # noqa: BLE001 (any failure: retry with a fresh browser)
                why = f"{type(e).__name__}: {e}"
            finally:
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:  # the whole group is gone already
                    pass
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    pass
                if proc.stderr is not None:
                    proc.stderr.close()
    raise RuntimeError(f"chromium gave no screenshot ({why})")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _capture(port: int, size: tuple[int, int], settle_s: float, deadline: float) -> bytes:
    """Wait for Chromium's DevTools endpoint and its page, set the viewport to ``size``, let
    the page run ``settle_s``, then capture the viewport as PNG bytes."""
    from websockets.sync.client import connect

    ws_url = None
    while ws_url is None:
        if time.monotonic() > deadline:
            raise TimeoutError("DevTools endpoint never came up")
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=2) as r:
                pages = [t for t in json.loads(r.read()) if t.get("type") == "page"]
            ws_url = pages[0]["webSocketDebuggerUrl"] if pages else None
        except OSError:
            pass
        if ws_url is None:
            time.sleep(0.2)
    with connect(ws_url, max_size=None, open_timeout=10) as ws:

        def call(i: int, method: str, params: dict) -> dict:
            ws.send(json.dumps({"id": i, "method": method, "params": params}))
            while True:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise TimeoutError(f"no answer to {method} before the deadline")
                msg = json.loads(ws.recv(timeout=remaining))
                if msg.get("id") == i:
                    if "error" in msg:
                        raise RuntimeError(f"DevTools {method}: {msg['error']}")
                    return msg["result"]

        call(1, "Emulation.setDeviceMetricsOverride",
             {"width": size[0], "height": size[1], "deviceScaleFactor": 1, "mobile": False})
        time.sleep(max(0.0, min(settle_s, deadline - time.monotonic())))
        return base64.b64decode(call(2, "Page.captureScreenshot", {"format": "png"})["data"])
