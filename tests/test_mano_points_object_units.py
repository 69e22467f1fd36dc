"""reference_from_mano_points detects the hand points' unit, not the object's: object positions
in millimetres beside millimetre joints are refused in one line naming the reference, not
stored 1000x too far from the hand."""

from __future__ import annotations

import numpy as np
import pytest

from dexplore.data.corpus import load_corpus
from dexplore.data.loaders import reference_from_mano_points
from dexplore.data.reference import ReferenceError


def test_millimetre_object_positions_are_refused():
    r = load_corpus().get("mug_000")
    ok = reference_from_mano_points("mm_hand", r.object_pos, r.object_quat, "mug", r.fps, joints=r.keypoints * 1000)
    assert np.abs(ok.keypoints - r.keypoints).max() < 1e-6  # the hand's millimetres are read
    assert np.abs(ok.object_pos - r.object_pos).max() < 1e-6
    with pytest.raises(ReferenceError, match=r"^reference 'mm_both': object_pos: the object is [0-9.]+ m from the "
                                             r"wrist .*object_pos must be in metres.*millimetres\?$"):
        reference_from_mano_points("mm_both", r.object_pos * 1000, r.object_quat, "mug", r.fps,
                                   joints=r.keypoints * 1000)
