"""The viser viewer in a real headless browser: a client connects over websocket, the scene
handles exist, the screenshot is not blank, and the viewer shuts down cleanly."""

from __future__ import annotations

import os
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from test_rollout import toy_rollout

from dexplore.viewer.app import RolloutViewer
from dexplore.viewer.browser import screenshot
from dexplore.viewer.scene import envelope_anchor

CHROMIUM = "/usr/bin/chromium"
DOCS_PNG = Path(__file__).resolve().parents[1] / "docs" / "viewer.png"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def port_open(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def test_envelope_anchor():
    assert envelope_anchor("object_pos") == "object"
    assert envelope_anchor("fingertip_pos") == "fingertips"
    assert envelope_anchor("object_rot") is None
    assert envelope_anchor("contact") is None


def test_playback_controls_without_browser():
    r = toy_rollout(T=20)
    port = free_port()
    with RolloutViewer(port=port, playback_hz=100.0) as v:
        v.gui_playing.value = False
        v.add_rollouts([r, r])
        assert v.gui_rollout.options[1].startswith("1: toy_grasp world 0")
        v._seek(7)
        time.sleep(0.1)
        assert v.frame == 7
        v._step(+1)
        v._seek(99)                          # clamps to the last frame
        assert v.frame == 19
        v.gui_playing.value = True
        v._seek(0)
        time.sleep(0.5)                      # 30 fps: about 15 frames in 0.5 s
        assert 3 <= v.frame <= 19
        np.testing.assert_allclose(v.scene.handles["/object"].position,
                                   r.object_pose[v.frame, :3], atol=0.02)
    assert not port_open(port)


@pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"{CHROMIUM} absent (apt-get install chromium)")
def test_browser_renders_scene(tmp_path):
    r = toy_rollout(T=40)
    port = free_port()
    v = RolloutViewer(port=port)
    try:
        v.add_rollouts([r])
        v.gui_playing.value = False
        v._seek(30)                          # fingers closed, object lifted, contacts on
        shot = tmp_path / "viewer.png"
        # Generous timeouts: CI shares 2 cores and SwiftShader renders WebGL on the CPU.
        worker = threading.Thread(target=screenshot, args=(v.url, shot),
                                  kwargs={"timeout_s": 240.0}, daemon=True)
        worker.start()
        assert v.wait_for_client(timeout=90.0), "the browser never connected over websocket"
        worker.join(timeout=250.0)
        assert not worker.is_alive() and shot.is_file()
        names = set(v.scene.handles)
        for name in ("/hand/palm", "/hand/th_dist", "/object", "/reference/skeleton",
                     "/reference/keypoints", "/reference/object", "/scopes/object_pos/0",
                     "/scopes/fingertip_pos/4", "/contacts/f0_dist"):
            assert name in names, name
        assert not any(n.startswith("/scopes/object_rot") for n in names)   # not a length
        assert v.scene.handles["/contacts/f0_dist"].visible
        assert not v.scene.handles["/contacts/palm"].visible
        np.testing.assert_allclose(v.scene.handles["/scopes/object_pos/0"].scale,
                                   [r.scope_envelopes[30, 0]] * 3, rtol=1e-5)
    finally:
        v.close()
    import matplotlib.image

    img = matplotlib.image.imread(shot)[..., :3]
    assert img.shape[:2] == (800, 1280)
    # Background is near-white: the scene (grey hand, orange box, blue ghost) must cover
    # a visible share of pixels and make the image far from uniform.
    background = np.all(img > 0.93, axis=-1)
    orange = (img[..., 0] > 0.6) & (img[..., 2] < 0.45)
    assert img.std() > 0.05 and background.mean() < 0.97 and orange.sum() > 200
    assert not port_open(port)
    assert not v._thread.is_alive()
    leftovers = [t for t in threading.enumerate() if not t.daemon and t is not threading.main_thread()]
    assert leftovers == []
    if os.environ.get("DEXPLORE_WRITE_DOCS"):
        DOCS_PNG.parent.mkdir(exist_ok=True)
        DOCS_PNG.write_bytes(shot.read_bytes())
