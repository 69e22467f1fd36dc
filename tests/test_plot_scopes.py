"""dexplore-plot's scope heatmaps: the failure ratios it shows next to the envelopes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from dexplore.cli.plot import failure_ratios, plot_scopes

CRITERIA = ["keypoints", "object_position", "object_rotation", "surface_vectors", "contacts"]


def _state(columns: int) -> dict:
    r = torch.zeros(2, 3, columns)
    r[0, 0, :2] = torch.tensor([10.0, 4.0])          # 10 rollouts through (0, 0), 4 failed
    r[0, 1, :2] = torch.tensor([5.0, 5.0])
    if columns == 7:
        r[0, 0, 2:] = torch.tensor([1.0, 0.0, 0.0, 0.0, 3.0])   # 1 by keypoints, 3 by contacts
        r[0, 1, 2:] = torch.tensor([5.0, 5.0, 0.0, 0.0, 0.0])   # all 5 by keypoints and object position
    return {"kappa": torch.rand(2, 3, 5), "rollouts": r, "lengths": torch.tensor([3, 2]),
            "sequence_names": ["a", "b"], "criteria": CRITERIA}


def test_failure_ratios_per_criterion_and_any():
    per, anyr, total = failure_ratios(_state(7))
    np.testing.assert_allclose(per[0, 0], [0.1, 0.0, 0.0, 0.0, 0.3])
    np.testing.assert_allclose(per[0, 1], [1.0, 1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(anyr[0, :2], [0.4, 1.0])
    assert np.isnan(per[1]).all() and np.isnan(anyr[1]).all() and np.isnan(anyr[0, 2])  # no rollouts there
    np.testing.assert_array_equal(total[0], [10.0, 5.0, 0.0])
    per_old, anyr_old, _ = failure_ratios(_state(2))  # written before the per-criterion counts
    assert per_old is None
    np.testing.assert_allclose(anyr_old[0, :2], [0.4, 1.0])
    assert failure_ratios({"kappa": torch.zeros(1, 1, 5)}) == (None, None, None)


def test_heatmaps_put_a_ratio_row_under_the_envelopes(tmp_path: Path):
    import matplotlib.image as mpimg

    heights = {}
    for name, state in (("none", {k: v for k, v in _state(7).items() if k != "rollouts"}), ("old", _state(2)),
                        ("new", _state(7))):
        out = plot_scopes(state["kappa"].numpy(), state["lengths"].numpy(), state["sequence_names"],
                          tmp_path / f"{name}.png", CRITERIA, failure_ratios(state), "per_criterion")
        img = mpimg.imread(out)
        heights[name] = img.shape[:2]
    assert heights["new"][0] == heights["old"][0] > 1.8 * heights["none"][0]  # two rows against one
    assert heights["new"][1] > heights["none"][1]  # and the any-criterion column
