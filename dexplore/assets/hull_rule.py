"""Collision hulls chosen per object from its shape (`SimConfig.hull_rule` "shape"), instead of
the object's own (pinned) hulls.

The rule, for an object's watertight mesh with solidity s = mesh volume / convex-hull volume:

1. s >= ``convex_solidity`` (default 0.95): one hull, the convex hull of the mesh (qhull). A
   convex object gains nothing from more pieces, and a near-convex one loses at most a
   (1 - s) share of volume to the hull (its mass grows by up to 1/s - 1 at the same density).
2. otherwise, with ``tolerance`` > 0 [m]: CoACD with concavity threshold
   ``clip(tolerance / L, 0.01, 1)``, L the mesh's largest extent [m] (CoACD measures concavity
   on the mesh scaled to its bounding box, so one threshold for every object is a tolerance
   that grows with its size; this makes it the same absolute tolerance for every object), and at
   most ``max_hulls`` hulls;
3. otherwise (``tolerance`` 0, the default): the object's own hulls, unchanged.

On the bundled library (2026-12-20 hulls) the default rule changes one object: apple (s = 0.985,
10 hulls) becomes one hull; box, sphere and cylinder already have one, the rest keep theirs.

Branches 1 and 2 are cached like CoACD's results (:mod:`dexplore.assets.convex`): a file
``rule-<hash>.npz`` in the hull cache, the hash covering the mesh and every rule parameter.
Branch 1 gives the same hulls on every install (qhull of the same points); branch 2 gives
what CoACD gives on the machine that ran it (shipped hulls exist for the pinned parameters only).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh

from .convex import Hull, convex_decompose, load_hulls, mesh_hash, save_hulls, user_cache_dir


@dataclass(frozen=True)
class HullRule:
    """The rule's parameters (see the module docstring)."""

    convex_solidity: float = 0.95
    """Solidity at or above which an object gets one hull."""
    tolerance: float = 0.0
    """Concavity tolerance [m] of a CoACD run for the other objects; 0: they keep their hulls."""
    max_hulls: int = 20
    """At most this many hulls from such a CoACD run."""

    def validate(self) -> "HullRule":
        if not 0.0 < self.convex_solidity <= 1.0:
            raise ValueError(f"hull rule: convex_solidity must be in (0, 1], got {self.convex_solidity}")
        if self.tolerance < 0.0:
            raise ValueError(f"hull rule: tolerance must be >= 0 m, got {self.tolerance}")
        if self.max_hulls < 1:
            raise ValueError(f"hull rule: max_hulls must be >= 1, got {self.max_hulls}")
        return self


def solidity(mesh: trimesh.Trimesh) -> float:
    """Mesh volume / convex-hull volume (1 for a convex mesh)."""
    return float(mesh.volume / mesh.convex_hull.volume)


def coacd_threshold(mesh: trimesh.Trimesh, tolerance: float) -> float:
    """CoACD concavity threshold of branch 2: tolerance / largest extent, clipped to [0.01, 1]."""
    return float(np.clip(tolerance / float(np.max(mesh.extents)), 0.01, 1.0))


def rule_hulls(mesh: trimesh.Trimesh, own_hulls, rule: HullRule, cache_dir: Path | None = None,
               name: str | None = None) -> tuple[Hull, ...]:
    """The hulls ``rule`` gives an object of watertight ``mesh`` whose own hulls are ``own_hulls``
    (returned as they are by branch 3). ``cache_dir``: the hull cache (default the user's)."""
    rule.validate()
    s = solidity(mesh)
    if s < rule.convex_solidity and rule.tolerance == 0.0:
        return tuple(own_hulls)
    folder = Path(cache_dir) if cache_dir is not None else user_cache_dir()
    cached = folder / f"rule-{mesh_hash(mesh, {'hull_rule': asdict(rule)})}.npz"
    if cached.is_file():
        return tuple(load_hulls(cached))
    if s >= rule.convex_solidity:
        hull = trimesh.convex.convex_hull(np.asarray(mesh.vertices, np.float64))
        hulls = [(hull.vertices.astype(np.float32), hull.faces.astype(np.int32))]
    else:
        hulls = convex_decompose(mesh, max_hulls=rule.max_hulls, threshold=coacd_threshold(mesh, rule.tolerance),
                                 cache_dir=folder, name=name)
    save_hulls(cached, hulls)
    return tuple(load_hulls(cached))  # what a later call reads, bit for bit
