"""The viser viewer without a browser: envelope anchors, playback controls, clean shutdown.
The real headless-browser test (env-aware path) is in test_viewer_env.py."""

from __future__ import annotations

import socket
import time

import numpy as np
from test_rollout import toy_rollout

from dexplore.viewer.app import RolloutViewer
from dexplore.viewer.scene import envelope_anchor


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
        # 30 fps: about 15 frames in 0.5 s. Wait up to 5 s: in a loaded full-suite run the
        # playback thread was once seen not to have advanced within 0.5 s (3 runs in a row)
        deadline = time.monotonic() + 5.0
        time.sleep(0.5)
        while v.frame < 3 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert 3 <= v.frame <= 19
        np.testing.assert_allclose(v.scene.handles["/object"].position,
                                   r.object_pose[v.frame, :3], atol=0.02)
    assert not port_open(port)


def test_scene_builds_without_warnings():
    """Showing a rollout draws every handle with viser's current API: no DeprecationWarning
    (the skeleton's width is 3 screen pixels, as ``line_width=3`` drew it)."""
    import warnings

    import viser

    from dexplore.viewer.scene import RolloutScene

    server = viser.ViserServer(port=free_port(), verbose=False)
    try:
        scene = RolloutScene(server)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            scene.show(toy_rollout(T=5), 2)
        skeleton = scene.handles["/reference/skeleton"]
        assert skeleton.thickness == 3.0 and skeleton.thickness_units == "screen"
    finally:
        server.stop()
