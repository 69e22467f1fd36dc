"""The viser scene of one rollout frame: robot hand and object as simulated, the human
reference as a ghost (MANO skeleton + translucent object), RSE scope envelopes, contact
markers, and for a vision student its depth camera (a frustum) and its labelled point cloud.
:class:`RolloutScene` owns the scene handles; :meth:`RolloutScene.show` moves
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
            "contact markers", "camera", "point cloud")
"""Names of the toggleable scene layers (one GUI checkbox each)."""

HAND_COLOR = (170, 180, 195)
OBJECT_COLOR = (230, 140, 60)
GHOST_COLOR = (60, 140, 255)
SCOPE_COLOR = (80, 200, 120)
CONTACT_COLOR = (240, 40, 40)
CAMERA_COLOR = (40, 40, 40)
POINT_COLORS = np.array([(0, 0, 0), (0, 170, 170), (150, 60, 220)], np.uint8)
"""Point colour by ``Rollout.point_label``: empty (never drawn), object (teal), hand (purple)."""
FRUSTUM_SCALE = 0.04
"""Drawn frustum depth [m] (the real camera stands 0.5-0.8 m away)."""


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
    ``/contacts/<body>``, and with a recorded camera ``/student/camera`` (frustum) and
    ``/student/points`` (the cloud, coloured by :data:`POINT_COLORS`)."""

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
            "/reference/skeleton", bones, colors=GHOST_COLOR, thickness=3.0, thickness_units="screen")
        self.handles["/reference/keypoints"] = scene.add_point_cloud(
            "/reference/keypoints", np.zeros((21, 3), np.float32), colors=GHOST_COLOR,
            point_size=0.005, point_shape="circle")
        self._scope_key = ()
        self._camera_key = None

    def _build_camera(self, rollout: Rollout) -> None:
        self._clear("/student/")
        self._camera_key = (rollout.camera_fov, None if rollout.points is None else rollout.points.shape[1])
        if rollout.points is None:
            return
        scene = self.server.scene
        fov, aspect = rollout.camera_fov
        self.handles["/student/camera"] = scene.add_camera_frustum(
            "/student/camera", fov=fov, aspect=aspect, scale=FRUSTUM_SCALE, color=CAMERA_COLOR)
        P = rollout.points.shape[1]
        self.handles["/student/points"] = scene.add_point_cloud(
            "/student/points", np.zeros((P, 3), np.float32), colors=np.zeros((P, 3), np.uint8),
            point_size=0.007, point_shape="circle")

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
        if (rollout.camera_fov, None if rollout.points is None else rollout.points.shape[1]) != self._camera_key:
            self._build_camera(rollout)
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
            if rollout.points is not None:
                self._show_camera(rollout, t)

    def _show_camera(self, rollout: Rollout, t: int) -> None:
        cam, pts = self.handles["/student/camera"], self.handles["/student/points"]
        pose = rollout.camera_pose[t]
        cam.position, cam.wxyz = pose[:3], opencv_wxyz(pose[3:])
        cam.visible = self.visible["camera"]
        p, lab = student_points(rollout, t)
        pts.points, pts.colors = p, POINT_COLORS[lab]
        pts.visible = bool(self.visible["point cloud"] and (lab > 0).any())


def student_points(rollout: Rollout, t: int) -> tuple[np.ndarray, np.ndarray]:
    """Frame ``t``'s cloud as drawn: (P, 3) points and (P,) labels, empty slots moved onto the
    first filled one (the drawn cloud keeps P points, so an update never resizes it)."""
    p, lab = rollout.points[t].copy(), rollout.point_label[t].astype(np.int64)
    filled = lab > 0
    if filled.any() and not filled.all():
        first = int(np.argmax(filled))
        p[~filled], lab[~filled] = p[first], lab[first]
    return p, lab


def opencv_wxyz(q_xyzw: np.ndarray) -> np.ndarray:
    """A camera -> world rotation of a camera looking along -Z with +Y up (``WorldCamera``), as
    the wxyz of the same camera in viser's frustum convention (looking along +Z, +Y down):
    the rotation composed with a half turn about the camera's x axis."""
    x, y, z, w = (float(c) for c in q_xyzw)
    # q * (x=1, y=0, z=0, w=0)
    return np.array([-x, w, z, -y], np.float64)


def _rotate(q_xyzw: np.ndarray, v: np.ndarray) -> np.ndarray:
    u, w = np.asarray(q_xyzw[:3], np.float64), float(q_xyzw[3])
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)
