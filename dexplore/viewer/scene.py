"""The viser scene of one rollout frame: robot hand and object as simulated, the human
reference as a ghost (MANO skeleton + translucent object), RSE scope envelopes, contact
markers. :class:`RolloutScene` owns the scene handles; :meth:`RolloutScene.show` moves
them to frame t of a rollout (host work only: a few small websocket messages).
"""

from __future__ import annotations

import numpy as np

from dexplore.viewer.geometry import SceneGeometry
from dexplore.viewer.rollout import Rollout

__all__ = ["MANO_PARENTS", "OVERLAYS", "RolloutScene", "envelope_anchor"]

MANO_PARENTS = (-1, 0, 1, 2, 3, 0, 5, 6, 7, 0, 9, 10, 11, 0, 13, 14, 15, 0, 17, 18, 19)
"""Parent of each of the 21 MANO keypoints (0 wrist; 1-4 thumb ... 17-20 pinky)."""
FINGERTIPS = (4, 8, 12, 16, 20)

OVERLAYS = ("hand", "object", "reference skeleton", "ghost object", "scope envelopes",
            "contact markers")
"""Names of the toggleable scene layers (one GUI checkbox each)."""

HAND_COLOR = (170, 180, 195)
OBJECT_COLOR = (230, 140, 60)
GHOST_COLOR = (60, 140, 255)
SCOPE_COLOR = (80, 200, 120)
CONTACT_COLOR = (240, 40, 40)


def envelope_anchor(name: str) -> str | None:
    """Where a scope envelope named ``name`` is drawn as a sphere of radius kappa:
    ``"object"`` (reference object position) for names with "object" and "pos",
    ``"fingertips"`` (reference fingertips) for names with "tip", "finger" or "keypoint",
    ``"wrist"`` for names with "wrist" and not "rot"; None (text only) otherwise, e.g. rotation
    or contact criteria whose kappa is not a length."""
    n = name.lower()
    if "rot" in n or "contact" in n:
        return None
    if "object" in n and "pos" in n:
        return "object"
    if any(k in n for k in ("tip", "finger", "keypoint")):
        return "fingertips"
    if "wrist" in n:
        return "wrist"
    return None


def _wxyz(q_xyzw: np.ndarray) -> np.ndarray:
    return np.asarray(q_xyzw, np.float64)[..., [3, 0, 1, 2]]


class RolloutScene:
    """Scene handles for one hand + object + reference, re-created when the geometry
    changes. Handle names: ``/hand/<body>``, ``/object``, ``/reference/skeleton``,
    ``/reference/keypoints``, ``/reference/object``, ``/scopes/<anchor>...``,
    ``/contacts/<body>``."""

    def __init__(self, server):
        self.server = server
        self.handles: dict[str, object] = {}
        self.visible = {k: True for k in OVERLAYS}
        self._geometry: SceneGeometry | None = None
        self._body_names: tuple[str, ...] = ()
        self._scope_key: tuple = ()
        self._contact_offsets = np.zeros((0, 3))

    # ------------------------------------------------------------------ building
    def _clear(self, prefix: str = "") -> None:
        for name in [n for n in self.handles if n.startswith(prefix)]:
            self.handles.pop(name).remove()

    def _build(self, rollout: Rollout) -> None:
        self._clear()
        scene = self.server.scene
        geom = rollout.geometry
        self._geometry, self._body_names = geom, rollout.body_names
        offsets = []
        for i, name in enumerate(rollout.body_names):
            v, f = geom.body_meshes[i] if geom is not None else (np.zeros((0, 3)), None)
            offsets.append(v.mean(axis=0) if len(v) else np.zeros(3))
            if geom is not None and len(f):
                self.handles[f"/hand/{name}"] = scene.add_mesh_simple(
                    f"/hand/{name}", v, f, color=HAND_COLOR, flat_shading=False)
            self.handles[f"/contacts/{name}"] = scene.add_icosphere(
                f"/contacts/{name}", radius=0.008, color=CONTACT_COLOR, subdivisions=2,
                cast_shadow=False, visible=False)
        self._contact_offsets = np.array(offsets).reshape(-1, 3)
        if geom is not None:
            ov, of = geom.object_mesh
            self.handles["/object"] = scene.add_mesh_simple(
                "/object", ov, of, color=OBJECT_COLOR)
            self.handles["/reference/object"] = scene.add_mesh_simple(
                "/reference/object", ov, of, color=GHOST_COLOR, opacity=0.35, cast_shadow=False,
                receive_shadow=False)
        bones = np.zeros((20, 2, 3), np.float32)
        self.handles["/reference/skeleton"] = scene.add_line_segments(
            "/reference/skeleton", bones, colors=GHOST_COLOR, line_width=3.0)
        self.handles["/reference/keypoints"] = scene.add_point_cloud(
            "/reference/keypoints", np.zeros((21, 3), np.float32), colors=GHOST_COLOR,
            point_size=0.005, point_shape="circle")
        self._scope_key = ()

    def _build_scopes(self, rollout: Rollout) -> None:
        self._clear("/scopes/")
        key = rollout.scope_names
        for e, name in enumerate(key):
            anchor = envelope_anchor(name)
            count = len(FINGERTIPS) if anchor == "fingertips" else 1 if anchor else 0
            for k in range(count):
                h = f"/scopes/{name}/{k}"
                self.handles[h] = self.server.scene.add_icosphere(
                    h, radius=1.0, color=SCOPE_COLOR, opacity=0.5, subdivisions=2, wireframe=True,
                    cast_shadow=False, receive_shadow=False)
        self._scope_key = key

    # ------------------------------------------------------------------ per frame
    def show(self, rollout: Rollout, t: int) -> None:
        """Move every handle to frame ``t`` of ``rollout`` (rebuilding the handles first if
        the rollout's geometry, bodies or scopes differ from the last one shown)."""
        if rollout.geometry is not self._geometry or rollout.body_names != self._body_names \
                or not self.handles:
            self._build(rollout)
        if rollout.scope_names != self._scope_key:
            self._build_scopes(rollout)
        t = int(np.clip(t, 0, rollout.frame_count - 1))
        vis = self.visible
        with self.server.atomic():
            bp = rollout.body_pose[t]
            for i, name in enumerate(rollout.body_names):
                h = self.handles.get(f"/hand/{name}")
                if h is not None:
                    h.position, h.wxyz = bp[i, :3], _wxyz(bp[i, 3:])
                    h.visible = vis["hand"]
                c = self.handles[f"/contacts/{name}"]
                c.position = bp[i, :3] + _rotate(bp[i, 3:], self._contact_offsets[i])
                c.visible = bool(vis["contact markers"] and rollout.contacts[t, i])
            for key, pose, layer in (("/object", rollout.object_pose[t], "object"),
                                     ("/reference/object", rollout.ref_object_pose[t], "ghost object")):
                h = self.handles.get(key)
                if h is not None:
                    h.position, h.wxyz, h.visible = pose[:3], _wxyz(pose[3:]), vis[layer]
            kp = rollout.ref_keypoints[t]
            skel, pts = self.handles["/reference/skeleton"], self.handles["/reference/keypoints"]
            skel.points = np.stack([kp[1:], kp[list(MANO_PARENTS[1:])]], axis=1)
            pts.points = kp
            skel.visible = pts.visible = vis["reference skeleton"]
            for e, name in enumerate(rollout.scope_names):
                anchor = envelope_anchor(name)
                if anchor is None:
                    continue
                centres = {"object": rollout.ref_object_pose[t, None, :3],
                           "fingertips": kp[list(FINGERTIPS)], "wrist": kp[None, 0]}[anchor]
                radius = float(max(rollout.scope_envelopes[t, e], 1e-4))
                for k, centre in enumerate(centres):
                    h = self.handles[f"/scopes/{name}/{k}"]
                    h.position, h.scale, h.visible = centre, radius, vis["scope envelopes"]


def _rotate(q_xyzw: np.ndarray, v: np.ndarray) -> np.ndarray:
    u, w = np.asarray(q_xyzw[:3], np.float64), float(q_xyzw[3])
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)
