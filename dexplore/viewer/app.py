"""The browser viewer: a viser server that plays :class:`Rollout` records with GUI controls
(rollout picker, play / pause / step, speed, timeline scrubber, overlay toggles, reward
panel), on a background playback thread.

Rollouts come from a list (``add_rollouts``) or from a *rollout source*: a callable that
returns a fresh list of rollouts (e.g. "run the policy for one episode in a few worlds"),
called when the user presses "new rollouts" (and once at start-up).
"""

from __future__ import annotations

import threading
import time
from typing import Callable, Sequence

import numpy as np

from dexplore.viewer.rollout import Rollout
from dexplore.viewer.scene import OVERLAYS, RolloutScene

__all__ = ["RolloutSource", "RolloutViewer"]

CAMERA_POSITION = (0.22, -0.28, 0.22)
CAMERA_LOOK_AT = (0.0, 0.0, 0.06)

RolloutSource = Callable[[], Sequence[Rollout]]
"""Returns new rollouts (validated or not) each time it is called."""


def _label(i: int, r: Rollout) -> str:
    world = f" world {r.world_index}" if r.world_index >= 0 else ""
    return f"{i}: {r.sequence_name}{world} ({r.hand_name}, {r.object_name})"


class RolloutViewer:
    """A viser page playing rollouts.

    Args:
        host: interface to serve on (``127.0.0.1``: local only).
        port: TCP port (0 is not supported by viser; pick a free one).
        source: optional :data:`RolloutSource`.
        playback_hz: most scene updates per second sent to the browser.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 8080,
                 source: RolloutSource | None = None, playback_hz: float = 30.0):
        import viser

        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.server.scene.set_up_direction("+z")
        self.camera = (CAMERA_POSITION, CAMERA_LOOK_AT)
        """(position, look_at) [m] given to every browser that connects (see :meth:`aim`)."""
        self._aimed = False
        self.server.initial_camera.position = CAMERA_POSITION
        self.server.initial_camera.look_at = CAMERA_LOOK_AT
        self.server.on_client_connect(lambda client: _aim_camera(client, *self.camera))
        self.server.scene.add_grid("/table", width=1.0, height=1.0, cell_size=0.05,
                                   plane="xy", position=(0.0, 0.0, 0.0))
        self.scene = RolloutScene(self.server)
        self.source = source
        self.rollouts: list[Rollout] = []
        self._lock = threading.RLock()
        self._frame = 0
        self._period = 1.0 / playback_hz
        self._stop = threading.Event()
        self._dirty = threading.Event()
        self._build_gui()
        self._thread = threading.Thread(target=self._run, name="dexplore-viewer-playback",
                                        daemon=True)
        self._thread.start()
        if source is not None:
            self.add_rollouts(source(), replace=True)

    # ------------------------------------------------------------------ GUI
    def _build_gui(self) -> None:
        gui = self.server.gui
        self.gui_rollout = gui.add_dropdown("rollout", options=("(none)",))
        self.gui_playing = gui.add_checkbox("play", initial_value=True)
        with gui.add_folder("step"):
            back, fwd = gui.add_button("< frame"), gui.add_button("frame >")
        self.gui_speed = gui.add_slider("speed", min=0.1, max=4.0, step=0.1, initial_value=1.0)
        self.gui_frame = gui.add_slider("frame", min=0, max=1, step=1, initial_value=0)
        self.gui_loop = gui.add_checkbox("loop", initial_value=True)
        if self.source is not None:
            new = gui.add_button("new rollouts")
            new.on_click(lambda _: self.add_rollouts(self.source(), replace=True))
        with gui.add_folder("overlays"):
            self.gui_overlays = {k: gui.add_checkbox(k, initial_value=True) for k in OVERLAYS}
        with gui.add_folder("reward terms"):
            self.gui_rewards = gui.add_markdown("(no rollout)")

        back.on_click(lambda _: self._step(-1))
        fwd.on_click(lambda _: self._step(+1))
        self.gui_frame.on_update(lambda _: self._seek(int(self.gui_frame.value)))
        self.gui_rollout.on_update(lambda _: self._dirty.set())
        self.gui_playing.on_update(lambda _: self._dirty.set())
        for k, box in self.gui_overlays.items():
            box.on_update(lambda _, k=k, box=box: self._set_overlay(k, box.value))

    def _set_overlay(self, name: str, value: bool) -> None:
        self.scene.visible[name] = bool(value)
        self._dirty.set()

    def _step(self, delta: int) -> None:
        self.gui_playing.value = False
        self._seek(self._frame + delta)

    def _seek(self, frame: int) -> None:
        with self._lock:
            r = self.current
            if r is None:
                return
            self._frame = int(np.clip(frame, 0, r.frame_count - 1))
        self._dirty.set()

    # ------------------------------------------------------------------ data
    @property
    def current(self) -> Rollout | None:
        """The rollout picked in the dropdown (None before any is added)."""
        with self._lock:
            if not self.rollouts:
                return None
            try:
                i = int(str(self.gui_rollout.value).split(":", 1)[0])
            except ValueError:
                i = 0
            return self.rollouts[min(i, len(self.rollouts) - 1)]

    @property
    def frame(self) -> int:
        return self._frame

    def add_rollouts(self, rollouts: Sequence[Rollout], replace: bool = False) -> None:
        """Validate and append (or replace all with) ``rollouts``; selects the first new one."""
        checked = [r.validate(f"rollout {r.sequence_name!r}") for r in rollouts]
        with self._lock:
            if replace:
                self.rollouts = []
            first = len(self.rollouts)
            self.rollouts.extend(checked)
            labels = tuple(_label(i, r) for i, r in enumerate(self.rollouts)) or ("(none)",)
            self.gui_rollout.options = labels
            if checked:
                self.gui_rollout.value = labels[first]
            self._frame = 0
            if checked and not self._aimed:     # the first rollouts: look at them, once
                self.aim_at(checked[0])
        self._dirty.set()

    def aim(self, look_at, position=None, distance: float = 0.35) -> None:
        """Point every browser's camera (and those that connect later) at ``look_at`` [m],
        from ``position`` (default: ``distance`` [m] away, from the front-right, above)."""
        look_at = np.asarray(look_at, np.float64).reshape(3)
        if position is None:
            d = np.array(CAMERA_POSITION) - np.array(CAMERA_LOOK_AT)
            position = look_at + d / np.linalg.norm(d) * distance
        self.camera = (tuple(float(x) for x in position), tuple(float(x) for x in look_at))
        self.server.initial_camera.position, self.server.initial_camera.look_at = self.camera
        for client in self.server.get_clients().values():
            _aim_camera(client, *self.camera)
        self._aimed = True

    def aim_at(self, r: Rollout, t: int = 0, distance: float = 0.35, azimuth: float = 0.6,
               elevation: float = 0.5) -> None:
        """:meth:`aim` at the middle of the object and the hand's first body at frame ``t``,
        from the object's side (the palm faces the camera, not its back): the camera sits
        ``distance`` [m] away along the palm-to-object direction turned by ``azimuth`` [rad]
        about z and raised by ``elevation`` [rad]."""
        obj = r.object_pose[t, :3].astype(np.float64)
        if not r.body_names:
            self.aim(obj, distance=distance)
            return
        palm = r.body_pose[t, 0, :3].astype(np.float64)
        d = obj - palm
        yaw = np.arctan2(d[1], d[0]) + azimuth if np.hypot(d[0], d[1]) > 1e-6 else -np.pi / 4
        direction = np.array([np.cos(yaw) * np.cos(elevation), np.sin(yaw) * np.cos(elevation), np.sin(elevation)])
        look_at = 0.5 * (obj + palm)
        self.aim(look_at, position=look_at + distance * direction)

    # ------------------------------------------------------------------ playback
    def _render(self, r: Rollout) -> None:
        self.scene.show(r, self._frame)
        if int(self.gui_frame.max) != r.frame_count - 1:
            self.gui_frame.max = max(1, r.frame_count - 1)
        if int(self.gui_frame.value) != self._frame:
            self.gui_frame.value = self._frame
        self.gui_rewards.content = _reward_table(r, self._frame)

    def _run(self) -> None:
        last = time.perf_counter()
        while not self._stop.is_set():
            changed = self._dirty.wait(self._period)
            now = time.perf_counter()
            with self._lock:
                r = self.current
                # Paused and nothing changed: send nothing (an idle page costs no CPU).
                if r is None or not (changed or self.gui_playing.value):
                    self._dirty.clear()
                    last = now
                    continue
                if self.gui_playing.value:
                    advance = int((now - last) * r.fps * float(self.gui_speed.value))
                    if advance:
                        nxt = self._frame + advance
                        if nxt >= r.frame_count:
                            nxt = nxt % r.frame_count if self.gui_loop.value else r.frame_count - 1
                        self._frame = nxt
                        last = now
                else:
                    last = now
                self._dirty.clear()
                self._render(r)

    def wait_for_client(self, timeout: float = 30.0) -> bool:
        """Block until a browser is connected (True) or ``timeout`` [s] passes (False)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.server.get_clients():
                return True
            time.sleep(0.1)
        return False

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}/"

    def close(self) -> None:
        """Stop playback and the server (frees the port; joins the playback thread)."""
        self._stop.set()
        self._dirty.set()
        self._thread.join(timeout=5.0)
        self.server.stop()

    def __enter__(self) -> "RolloutViewer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _aim_camera(client, position=CAMERA_POSITION, look_at=CAMERA_LOOK_AT) -> None:
    client.camera.position = position
    client.camera.look_at = look_at
    client.camera.up_direction = (0.0, 0.0, 1.0)


def _reward_table(r: Rollout, t: int) -> str:
    lines = [f"**{r.sequence_name}**, frame {t} / {r.frame_count - 1} ({t / r.fps:.2f} s)", ""]
    if r.reward_names:
        lines += ["| term | value |", "|---|---|"]
        lines += [f"| {n} | {r.reward_terms[t, i]:.3f} |" for i, n in enumerate(r.reward_names)]
        lines += [f"| **total** | {r.reward_terms[t].sum():.3f} |"]
    if r.scope_names:
        lines += ["", "| scope | kappa |", "|---|---|"]
        lines += [f"| {n} | {r.scope_envelopes[t, i]:.4f} |" for i, n in enumerate(r.scope_names)]
    if r.body_names:
        lines += ["", f"contacts: {int(r.contacts[t].sum())} / {len(r.body_names)} bodies"]
    return "\n".join(lines)
