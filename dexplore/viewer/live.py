"""Streaming API for ``dexplore-train --viewer``: :class:`LiveViewer`.

Two feeds: :meth:`LiveViewer.on_step` (a runner step hook, ``OnPolicyRunner.add_step_hook``:
every ``every``-th env step it records the chosen worlds of a ``DexploreEnv`` through
:class:`dexplore.viewer.env_recorder.EnvRecorder`: robot, reference ghost at the world's
(sequence, frame), scope envelopes, reward terms), and :meth:`LiveViewer.update_from_world`
(a bare ``HandObjectWorld`` plus optional extras).

Cost on the training loop: each recorded step does host copies of the chosen worlds'
read-outs (per world: hand body poses, joints, object pose, contacts, reward terms, four
envelope values; a few hundred floats, a few small device-to-host copies) and a list append
under a lock; other steps cost one modulo. Building rollouts and sending scene updates
happen on the viewer's own threads (``publish_hz``, playback), never in the caller; it never
blocks on the browser. ``record_seconds`` sums the time spent in the caller.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Sequence

from dexplore.viewer.app import RolloutViewer
from dexplore.viewer.errors import RolloutError
from dexplore.viewer.recorder import RolloutRecorder

__all__ = ["LiveViewer"]


class LiveViewer:
    """A :class:`RolloutViewer` fed by a training loop.

    Args:
        env: optional ``DexploreEnv`` whose worlds :meth:`on_step` records (it may also be
            given at the first :meth:`on_step` call).
        host, port: where to serve (``127.0.0.1`` by default: local only).
        worlds: how many worlds :meth:`on_step` records (spread over the env's worlds).
        every: :meth:`on_step` records every ``every``-th step (1: all).
        max_frames: frames kept per world (oldest dropped).
        publish_hz: how often the buffered frames become the rollouts shown.
    """

    def __init__(self, env=None, host: str = "127.0.0.1", port: int = 8080, worlds: int = 4,
                 every: int = 2, max_frames: int = 300, publish_hz: float = 2.0):
        if every < 1 or worlds < 1:
            raise ValueError(f"LiveViewer: every and worlds must be >= 1, got {every}, {worlds}")
        self.viewer = RolloutViewer(host=host, port=port)
        self.viewer.gui_loop.value = False
        self.env, self.worlds, self.every = env, int(worlds), int(every)
        self.record_seconds = 0.0
        """Wall time [s] spent recording in the caller (the training loop)."""
        self.recorded_steps = 0
        self._env_rec = None
        self.last_error: str | None = None
        """Why the last publish was skipped (a rollout that failed validation), or None."""
        self.max_frames = max_frames
        self._frames: deque = deque(maxlen=max_frames)
        self._lock = threading.Lock()
        self._recorder: RolloutRecorder | None = None
        self._build = None          # frames -> rollouts, for the current recording
        self._names: tuple[tuple[str, ...], tuple[str, ...]] = ((), ())
        self._new = threading.Event()
        self._stop = threading.Event()
        self._period = 1.0 / publish_hz
        self._thread = threading.Thread(target=self._publish_loop, name="dexplore-live-publish", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return self.viewer.url

    def on_step(self, env, step: int) -> None:
        """Runner step hook: every ``every``-th ``step``, record the chosen worlds of ``env``
        (a ``DexploreEnv``; the worlds are ``spread_worlds(env.num_envs, worlds)``)."""
        if step % self.every:
            return
        from dexplore.viewer.env_recorder import EnvRecorder, spread_worlds

        t0 = time.perf_counter()
        rec = self._env_rec
        if rec is None or rec.env is not env:
            rec = EnvRecorder(env, spread_worlds(env.num_envs, self.worlds))
            with self._lock:
                self._env_rec, self._recorder, self._build = rec, None, rec.rollouts
                self._frames.clear()
        frame = rec.capture()
        with self._lock:
            self._frames.append(frame)
        self._new.set()
        self.recorded_steps += 1
        self.record_seconds += time.perf_counter() - t0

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
            build = lambda frames, rec=rec, n=names: rec.rollouts(reward_names=n[0], scope_names=n[1], frames=frames)
            with self._lock:
                self._recorder, self._names, self._env_rec, self._build = rec, names, None, build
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
                build, frames = self._build, list(self._frames)
            if build is None or not frames:
                continue
            try:
                rollouts = build(frames)
            except RolloutError as e:     # e.g. a diverged world's NaN: keep the last good rollouts
                self.last_error = str(e)
                continue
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
