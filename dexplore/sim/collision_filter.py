"""Collision-pair filtering at build (`SimConfig.collision_filter`) and the count of the pairs
MuJoCo Warp's broad phase tests, by class.

A world's shapes are the hand's (one collision group, so no hand-hand pair exists), the
object's convex hulls (one body: MuJoCo never collides them with each other) and the static
table. The pairs left are three classes: ``hand_hull`` (hand shapes x hulls), ``hand_table``
and ``hull_table``. Every one of them can touch in the built-in hands' task: the wrist slides
span +-2 m and its hinges are unlimited, so every hand shape can reach the table top and
every hull. No filter is therefore free of task change; each named class below removes
exactly the pairs it says, and must pass the sim-to-sim check (`dexplore-eval --sim
collision_filter=...`) before it is trusted:

- ``none`` (default): no pair is filtered.
- ``palm_table``: the shapes of the hand's root body (the palm) against the table.
- ``hand_table``: every hand shape against the table (the object still rests on it).
"""

from __future__ import annotations

import newton

from .config import COLLISION_FILTERS

PAIR_CLASSES = ("hand_hand", "hand_hull", "hand_table", "hull_table", "hull_hull")
"""The classes :func:`pair_counts` sorts a world's candidate pairs into."""


def filtered_hand_shapes(hb: newton.ModelBuilder, root_body: int, mode: str) -> list[int]:
    """Indices (into the hand builder ``hb``) of the colliding hand shapes whose pair with the
    table ``mode`` removes: none, those on body ``root_body`` (palm_table) or all (hand_table)."""
    if mode not in COLLISION_FILTERS:
        raise ValueError(f"collision_filter {mode!r} is not one of {', '.join(COLLISION_FILTERS)}")
    if mode == "none":
        return []
    colliding = [s for s in range(hb.shape_count) if hb.shape_flags[s] & int(newton.ShapeFlags.COLLIDE_SHAPES)]
    if mode == "palm_table":
        return [s for s in colliding if hb.shape_body[s] == root_body]
    return colliding


def pair_counts(solver, model: newton.Model, world: int, table_label: str, object_label: str) -> dict:
    """Geom pairs of world ``world`` that MuJoCo Warp's broad phase tests every step (its
    ``nxn_geom_pair_filtered``, restricted to the geoms present in that world), by class of
    :data:`PAIR_CLASSES`, plus ``total``. Shapes are told apart by label: the table's is
    ``table_label``, the hulls' start with ``object_label``, every other shape is the hand's."""
    pairs = solver.mjw_model.nxn_geom_pair_filtered.numpy()
    to_shape = solver.mjc_geom_to_newton_shape.numpy()[world]
    labels = model.shape_label

    def kind(shape: int) -> str:
        name = labels[shape].rsplit("/", 1)[-1]
        if name == table_label:
            return "table"
        return "hull" if name.startswith(object_label) else "hand"

    counts = dict.fromkeys(PAIR_CLASSES, 0)
    for g1, g2 in pairs:
        s1, s2 = int(to_shape[g1]), int(to_shape[g2])
        if s1 < 0 or s2 < 0:  # a geom slot this world's object does not fill
            continue
        key = "_".join(sorted((kind(s1), kind(s2)), key=("hand", "hull", "table").index))
        counts[key] += 1
    counts["total"] = sum(counts.values())
    return counts

