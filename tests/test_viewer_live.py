"""Recorder and LiveViewer on a real HandObjectWorld (Inspire hand, 2 worlds, CPU)."""

from __future__ import annotations

import numpy as np
import pytest

from dexplore.viewer.live import LiveViewer
from dexplore.viewer.recorder import RolloutRecorder
from test_viewer import free_port, port_open


@pytest.fixture(scope="module")
def world():
    from dexplore.assets.hands import load_hand
    from dexplore.assets.objects import load_object
    from dexplore.sim.config import SimConfig
    from dexplore.sim.world import HandObjectWorld

    cfg = SimConfig(world_count=2, substeps=4, seed=0)
    return HandObjectWorld.build(load_hand("inspire"), [load_object("box")], np.array([0, 0]), cfg)


def test_recorder_matches_readouts(world):
    rec = RolloutRecorder(world, [1], sequence_names=["s"])
    for _ in range(3):
        world.step()
        rec.record(reward_terms=np.arange(6, dtype=np.float32).reshape(2, 3))
    (r,) = rec.rollouts(reward_names=("a", "b", "c"))
    assert r.frame_count == 3 and r.world_index == 1 and r.hand_name == "inspire"
    L = world.layout
    # last frame equals the live read-outs of world 1
    np.testing.assert_allclose(r.object_pose[-1], world.object_pose.numpy()[1])
    np.testing.assert_allclose(r.joint_q[-1], world.joint_q.numpy()[1])
    cols = [rec.hand_bodies.index(int(b)) for b in L.contact_bodies]
    np.testing.assert_allclose(r.body_pose[-1, cols], world.body_pose.numpy()[1], atol=1e-6)
    np.testing.assert_array_equal(r.reward_terms[-1], [3, 4, 5])
    assert len(r.geometry.body_meshes) == len(r.body_names)
    assert sum(len(f) for _, f in r.geometry.body_meshes) > 0


def test_live_viewer_stream(world):
    import time

    port = free_port()
    live = LiveViewer(port=port, publish_hz=20.0)
    try:
        for _ in range(4):
            world.step()
            live.update_from_world(world, [0, 1])
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not (live.viewer.rollouts and live.viewer.rollouts[0].frame_count == 4):
            time.sleep(0.05)
        assert [r.world_index for r in live.viewer.rollouts] == [0, 1]
        assert live.viewer.rollouts[0].frame_count == 4
    finally:
        live.close()
    assert not port_open(port)
