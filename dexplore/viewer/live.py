"""Streaming API for ``dexplore-train --viewer``: :class:`LiveViewer`.

Cost on the training loop: each :meth:`LiveViewer.update_from_world` call does host copies
of the chosen worlds' read-outs (per world: hand body poses, joints, object pose, contacts,
plus any extras given; a few hundred floats, one small device-to-host copy each) and a
list append under a lock. Building rollouts and sending scene updates happen on the
viewer's own threads (``publish_hz``, playback), never in the caller. Call it every K env
steps; it never blocks on the browser.
"""

from __future__ import annotations

import threading
from collections import deque
from typing import Sequence

from dexplore.viewer.app import RolloutViewer
from dexplore.viewer.recorder import RolloutRecorder

__all__ = ["LiveViewer"]


class LiveViewer:
    """A :class:`RolloutViewer` fed by a training loop.

    Args:
        host, port: where to serve (``127.0.0.1`` by default: local only).
        max_frames: frames kept per world (oldest dropped).
        publish_hz: how often the buffered frames become the rollouts shown.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 8080, max_frames: int = 300,
                 publish_hz: float = 2.0):
        self.viewer = RolloutViewer(host=host, port=port)
        self.viewer.gui_loop.value = False
        self.max_frames = max_frames
        self._frames: deque = deque(maxlen=max_frames)
        self._lock = threading.Lock()
        self._recorder: RolloutRecorder | None = None
        self._names: tuple[tuple[str, ...], tuple[str, ...]] = ((), ())
        self._new = threading.Event()
        self._stop = threading.Event()
        self._period = 1.0 / publish_hz
        self._thread = threading.Thread(target=self._publish_loop, name="dexplore-live-publish", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return self.viewer.url

    def update_from_world(self, world, world_ids: Sequence[int], *, ref_keypoints=None,
                          ref_object_pose=None, reward_terms=None, reward_names: Sequence[str] = (),
                          scope_envelopes=None, scope_names: Sequence[str] = (),
                          sequence_names: Sequence[str] | None = None) -> None:
        """Copy this step's state of ``world_ids`` (bounded host work, see the module doc).
        Extras are world-major (N, ...) env arrays (Warp, torch or NumPy): reference
        keypoints (N, 21, 3), reference object pose (N, 7), reward terms (N, R), scopes (N, E).
        A different world set, or reward/scope names, starts a new recording."""
        ids = [int(w) for w in world_ids]
        rec = self._recorder
        names = (tuple(reward_names), tuple(scope_names))
        if rec is None or rec.world is not world or rec.world_ids != ids or names != self._names:
            rec = RolloutRecorder(world, ids, sequence_names=sequence_names)
            with self._lock:
                self._recorder, self._names = rec, names
                self._frames.clear()
        frame = rec.capture(ref_keypoints=ref_keypoints, ref_object_pose=ref_object_pose,
                            reward_terms=reward_terms, scope_envelopes=scope_envelopes)
        with self._lock:
            self._frames.append(frame)
        self._new.set()

    def push(self, rollouts) -> None:
        """Show finished rollouts (e.g. from an evaluation episode) instead of the stream."""
        self.viewer.add_rollouts(list(rollouts), replace=True)

    def _publish_loop(self) -> None:
        while not self._stop.is_set():
            if not self._new.wait(self._period) or self._stop.is_set():
                continue
            self._new.clear()
            with self._lock:
                rec, frames, (rn, sn) = self._recorder, list(self._frames), self._names
            rollouts = rec.rollouts(reward_names=rn, scope_names=sn, frames=frames)
            v = self.viewer
            following = bool(v.gui_playing.value)
            v.add_rollouts(rollouts, replace=True) if not v.rollouts else self._swap(rollouts)
            if following:                       # live mode: show the newest frame
                v._seek(rollouts[0].frame_count - 1)
            self._stop.wait(self._period)

    def _swap(self, rollouts) -> None:
        # Keep the picked world and frame while the buffers grow.
        v = self.viewer
        with v._lock:
            if len(v.rollouts) == len(rollouts):
                v.rollouts[:] = [r.validate() for r in rollouts]
                v._dirty.set()
                return
        v.add_rollouts(rollouts, replace=True)

    def close(self) -> None:
        self._stop.set()
        self._new.set()
        self._thread.join(timeout=5.0)
        self.viewer.close()
