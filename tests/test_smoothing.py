"""Optional temporal smoothing before the quality report: exact on straight-line motion, removes
frame noise that alone fails the jitter limit, and is off by default."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dexplore.data import ReferenceError, load_corpus
from dexplore.data.object_meshes import reference_object_mesh
from dexplore.data.processing import smooth
from dexplore.data.quality import QualityThresholds, quality_report


def test_smoothing_keeps_uniform_motion_and_constant_rotation():
    """A Gaussian leaves a linear signal unchanged away from the ends (oracle: the input) and a
    constant rotation constant."""
    ref = load_corpus().get("box_000")
    t = ref.times[:, None]
    kp = ref.keypoints[0][None] + (t * [0.1, -0.05, 0.02])[:, None, :]
    quat = np.tile(Rotation.from_rotvec([0.2, 0.1, -0.3]).as_quat(), (ref.num_frames, 1))
    quat[::2] *= -1  # the same rotation with alternating signs
    lin = ref.replace(keypoints=kp, object_quat=quat)
    s = smooth(lin, 0.05)
    inner = slice(10, -10)  # 6.7 sigma from the ends at 30 Hz
    np.testing.assert_allclose(s.keypoints[inner], lin.keypoints[inner], atol=1e-5)
    assert np.allclose(np.abs(np.sum(s.object_quat * quat, axis=-1)), 1.0, atol=1e-6)
    assert s.meta["smoothing_sigma"] == 0.05 and smooth(lin, 0.0) is lin


def test_smoothing_rescues_a_noisy_reference_from_the_jitter_limit():
    ref = load_corpus().get("box_000")
    rng = np.random.default_rng(0)
    noisy = ref.replace(keypoints=ref.keypoints + rng.normal(scale=0.002, size=ref.keypoints.shape))
    mesh = reference_object_mesh(ref)
    limit = QualityThresholds().jitter
    raw = quality_report(noisy, mesh)
    assert raw.jitter > 2 * limit  # 2 mm of noise alone fails the limit
    fixed = quality_report(noisy, mesh, smoothing=0.05)
    assert fixed.jitter < limit
    assert fixed.jitter < quality_report(ref, mesh).jitter + 0.5 * limit
    # and the smoothed motion stays the motion: within 3 mm of the clean keypoints on average
    assert np.linalg.norm(smooth(noisy, 0.05).keypoints - ref.keypoints, axis=-1).mean() < 0.003


def test_negative_sigma_is_refused():
    with pytest.raises(ReferenceError, match=r"smoothing sigma must be >= 0"):
        smooth(load_corpus().get("box_000"), -0.1)
