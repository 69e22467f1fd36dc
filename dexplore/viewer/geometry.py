"""Triangle meshes for drawing a rollout: one mesh per hand body (in that body's frame,
made from the Newton model's collision shapes) and the object mesh (object frame).

Built once per scene (host work, not per frame); stored inside rollout files so a saved
rollout replays without rebuilding the simulation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dexplore.viewer.errors import RolloutError

__all__ = ["SceneGeometry", "geometry_from_model", "shape_mesh"]

Mesh = tuple[np.ndarray, np.ndarray]
"""(vertices (V, 3) float32 [m], faces (F, 3) int32)."""


@dataclass(frozen=True)
class SceneGeometry:
    """Meshes of the hand bodies (body frames) and of the object (object frame)."""

    body_meshes: tuple[Mesh, ...]
    """One (vertices (V, 3) float32 [m], faces (F, 3) int32) per hand body, in the body's
    frame; a body without shapes has V = F = 0."""
    object_mesh: Mesh
    """The object's surface in the object frame (the frame of ``object_pose``)."""

    def validate(self, where: str = "geometry") -> None:
        for i, (v, f) in enumerate((*self.body_meshes, self.object_mesh)):
            what = f"body mesh {i}" if i < len(self.body_meshes) else "object mesh"
            if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
                raise RolloutError(f"{where}: {what} has vertices {v.shape} / faces {f.shape}, "
                                   "expected (V, 3) / (F, 3)")
            if f.size and (f.min() < 0 or f.max() >= len(v)):
                raise RolloutError(f"{where}: {what} has face indices outside [0, {len(v)})")
            if not np.all(np.isfinite(v)):
                raise RolloutError(f"{where}: {what} has NaN or inf vertices")
        if len(self.object_mesh[1]) == 0:
            raise RolloutError(f"{where}: the object mesh has no faces")

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Flat arrays (``geom_*`` keys) for an npz file; inverse of :meth:`from_arrays`."""
        vs = [np.asarray(v, np.float32).reshape(-1, 3) for v, _ in self.body_meshes]
        fs = [np.asarray(f, np.int32).reshape(-1, 3) for _, f in self.body_meshes]
        return {
            "geom_body_vertices": np.concatenate(vs or [np.zeros((0, 3), np.float32)]),
            "geom_body_faces": np.concatenate(fs or [np.zeros((0, 3), np.int32)]),
            "geom_body_vertex_counts": np.array([len(v) for v in vs], np.int32),
            "geom_body_face_counts": np.array([len(f) for f in fs], np.int32),
            "geom_object_vertices": np.asarray(self.object_mesh[0], np.float32),
            "geom_object_faces": np.asarray(self.object_mesh[1], np.int32),
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], where: str) -> "SceneGeometry | None":
        """Rebuild from :meth:`to_arrays` output; None when there are no ``geom_*`` keys."""
        if not arrays:
            return None
        keys = ("geom_body_vertices", "geom_body_faces", "geom_body_vertex_counts",
                "geom_body_face_counts", "geom_object_vertices", "geom_object_faces")
        if missing := [k for k in keys if k not in arrays]:
            raise RolloutError(f"{where}: incomplete scene geometry, missing {missing}")
        vc, fc = arrays["geom_body_vertex_counts"], arrays["geom_body_face_counts"]
        bv, bf = arrays["geom_body_vertices"], arrays["geom_body_faces"]
        if len(vc) != len(fc) or vc.sum() != len(bv) or fc.sum() != len(bf):
            raise RolloutError(f"{where}: scene geometry counts do not match the vertex/face arrays")
        v_split = np.split(bv.astype(np.float32), np.cumsum(vc)[:-1]) if len(vc) else []
        f_split = np.split(bf.astype(np.int32), np.cumsum(fc)[:-1]) if len(fc) else []
        geom = cls(tuple(zip(v_split, f_split)),
                   (arrays["geom_object_vertices"].astype(np.float32),
                    arrays["geom_object_faces"].astype(np.int32)))
        geom.validate(where)
        return geom


def _quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate points v (..., 3) by unit quaternion q (4,) xyzw."""
    u, w = q[:3], q[3]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def shape_mesh(geo_type: int, scale, source=None) -> Mesh | None:
    """Triangle mesh of one Newton shape in the shape's own frame, or None for types the
    viewer does not draw (planes, heightfields, SDFs, Gaussians).

    Args:
        geo_type: ``newton.GeoType`` value.
        scale: ``model.shape_scale`` entry (radius / half extents / mesh scale [m]).
        source: ``model.shape_source`` entry (a ``newton.Mesh`` for mesh and convex shapes).
    """
    import newton

    G = newton.GeoType
    s = [float(x) for x in scale]
    kw = {"compute_inertia": False}
    if geo_type == G.SPHERE:
        m = newton.Mesh.create_sphere(s[0], **kw)
    elif geo_type == G.CAPSULE:
        m = newton.Mesh.create_capsule(s[0], s[1], up_axis=newton.Axis.Z, segments=12, **kw)
    elif geo_type == G.CYLINDER:
        m = newton.Mesh.create_cylinder(s[0], s[1], up_axis=newton.Axis.Z, **kw)
    elif geo_type == G.CONE:
        m = newton.Mesh.create_cone(s[0], s[1], up_axis=newton.Axis.Z, **kw)
    elif geo_type == G.BOX:
        m = newton.Mesh.create_box(s[0], s[1], s[2], duplicate_vertices=True, **kw)
    elif geo_type == G.ELLIPSOID:
        m = newton.Mesh.create_ellipsoid(s[0], s[1], s[2], **kw)
    elif geo_type in (G.MESH, G.CONVEX_MESH) and source is not None:
        v = np.asarray(source.vertices, np.float32).reshape(-1, 3) * np.asarray(s, np.float32)
        return v, np.asarray(source.indices, np.int32).reshape(-1, 3)
    else:
        return None
    return (np.asarray(m.vertices, np.float32).reshape(-1, 3),
            np.asarray(m.indices, np.int32).reshape(-1, 3))


def _merge(meshes: list[Mesh]) -> Mesh:
    if not meshes:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32)
    offsets = np.cumsum([0] + [len(v) for v, _ in meshes[:-1]])
    return (np.concatenate([v for v, _ in meshes]).astype(np.float32),
            np.concatenate([f + o for (_, f), o in zip(meshes, offsets)]).astype(np.int32))


def geometry_from_model(model, body_indices, object_body: int | None = None,
                        object_mesh: Mesh | None = None) -> SceneGeometry:
    """Per-body meshes from a Newton model's shapes (``shape_type``, ``shape_scale``,
    ``shape_transform``, ``shape_body``, ``shape_source``), each in its body's frame.

    Args:
        model: ``newton.Model``.
        body_indices: global body indices of the hand bodies to draw (usually world 0's).
        object_body: global body index of the object; its shapes (e.g. the convex hulls)
            become the object mesh unless ``object_mesh`` is given.
        object_mesh: (vertices, faces) of the object in its body frame (preferred: the
            smooth source mesh instead of the hulls).
    """
    types = model.shape_type.numpy()
    scales = model.shape_scale.numpy()
    xforms = model.shape_transform.numpy()
    bodies = model.shape_body.numpy()
    wanted = [int(b) for b in body_indices] + ([int(object_body)] if object_body is not None else [])
    per_body: dict[int, list[Mesh]] = {b: [] for b in wanted}
    for s in np.flatnonzero(np.isin(bodies, wanted)):
        m = shape_mesh(int(types[s]), scales[s], model.shape_source[s])
        if m is None:
            continue
        v = _quat_rotate(xforms[s, 3:7].astype(np.float64), m[0].astype(np.float64)) + xforms[s, :3]
        per_body[int(bodies[s])].append((v.astype(np.float32), m[1]))
    body_meshes = tuple(_merge(per_body[int(b)]) for b in body_indices)
    if object_mesh is None:
        if object_body is None:
            raise ValueError("geometry_from_model: give object_body or object_mesh")
        object_mesh = _merge(per_body[int(object_body)])
    obj = (np.asarray(object_mesh[0], np.float32), np.asarray(object_mesh[1], np.int32))
    geom = SceneGeometry(body_meshes, obj)
    geom.validate("geometry_from_model")
    return geom
