"""SimConfig.collision_filter: the pairs MuJoCo Warp's broad phase tests, counted on built
2-world models (one 1-hull box world, one 12-hull torus world), and a scripted grasp from the
corpus played with and without a filter."""

import sys
from pathlib import Path

import numpy as np
import pytest

from dexplore.assets.hands import load_hand
from dexplore.assets.objects import load_object
from dexplore.sim.builder import OBJECT_LABEL, TABLE_LABEL
from dexplore.sim.collision_filter import pair_counts
from dexplore.sim.config import SimConfig, SimConfigError
from dexplore.sim.world import HandObjectWorld

REPO = Path(__file__).resolve().parents[1]


def _build(hand, mode):
    objs = [load_object("box"), load_object("torus")]
    return HandObjectWorld.build(hand, objs, np.array([0, 1]), SimConfig(world_count=2, substeps=2,
                                                                         collision_filter=mode))


def _hand_shapes(world):
    """(colliding hand shapes, those on the palm) of world 0, read from the model's labels."""
    m = world.model
    body_of = m.shape_body.numpy()
    hand = [s for s in range(m.shape_count) if m.shape_world.numpy()[s] == 0 and m.shape_collision_group.numpy()[s] == -1]
    palm = [s for s in hand if m.body_label[body_of[s]].endswith("/palm")]
    return len(hand), len(palm)


@pytest.mark.parametrize("hand_name", ["inspire", "allegro"])
def test_each_filter_removes_exactly_the_pairs_it_names(hand_name):
    hand = load_hand(hand_name)
    counts = {}
    for mode in ("none", "palm_table", "hand_table"):
        w = _build(hand, mode)
        counts[mode] = [pair_counts(w.solver, w.model, i, TABLE_LABEL, OBJECT_LABEL) for i in range(2)]
        if mode == "none":
            n_hand, n_palm = _hand_shapes(w)
            hulls = [len(o.hulls) for o in w.objects]
    assert n_palm >= 1 and n_hand > n_palm and hulls == [1, 12]
    for i, h in enumerate(hulls):
        base = counts["none"][i]
        # today's pairs: no hand-hand (one collision group), no hull-hull (one body)
        assert base == {"hand_hand": 0, "hand_hull": n_hand * h, "hand_table": n_hand, "hull_table": h, "hull_hull": 0,
                        "total": n_hand * h + n_hand + h}
        for mode, removed in (("palm_table", n_palm), ("hand_table", n_hand)):
            got = counts[mode][i]
            assert got["hand_table"] == n_hand - removed
            assert {k: v for k, v in got.items() if k not in ("hand_table", "total")} == \
                {k: v for k, v in base.items() if k not in ("hand_table", "total")}
            assert got["total"] == base["total"] - removed


def test_an_unknown_filter_is_refused_in_one_line():
    with pytest.raises(SimConfigError, match="collision_filter 'palm' is not one of none, palm_table, hand_table"):
        SimConfig(world_count=1, collision_filter="palm").validate()


def test_scripted_grasp_lifts_the_box_as_far_with_the_palm_table_filter():
    """box_000 with the closure that lifts it furthest in experiments/grasp_feasibility.py
    (thumb yaw 0, pitch 0, fingers 0.3; palm 1.5 cm along its normal): with palm_table the box
    goes as high (within 5 mm) and stays within the evaluation's limits as long (within one
    frame) as without a filter. hand_table is not asserted: in this grasp the fingers touch the
    table, and the box then rose 8.2 cm instead of 10.4 cm (docs/speed.md)."""
    sys.path.insert(0, str(REPO / "experiments"))
    try:
        import grasp_feasibility as gf
    finally:
        sys.path.pop(0)
    from dexplore.data.corpus import load_corpus

    hand, ref = load_hand("inspire"), load_corpus().get("box_000")
    grid = [(np.array([0.0, 0.0, 0.3, 0.3, 0.3, 0.3], np.float32), np.array([0.015, 0.0, 0.0]), False)]
    runs = {mode: gf.run_sequence(hand, ref, grid, 4, 6, 1, 4, sim_overrides={"collision_filter": mode})
            for mode in ("none", "palm_table")}
    base, filtered = runs["none"], runs["palm_table"]
    assert base["lift_cm"][0] > 8.0  # the grasp does lift the box (10.4 cm when measured)
    assert abs(filtered["lift_cm"][0] - base["lift_cm"][0]) <= 0.5
    assert abs(filtered["frames_played"][0] - base["frames_played"][0]) <= 1
