"""Corpus API: the bundled default corpus, folders with and without index, file lists,
content hash, summary rows and bad corpora."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dexplore.assets.objects import object_names
from dexplore.data import Corpus, Reference, ReferenceError, corpus_summary, load_corpus, save_reference


@pytest.fixture(scope="module")
def default():
    return load_corpus()


def _ref(name, t=8, split=None, object_id="sphere", seed=0):
    rng = np.random.default_rng(seed)
    return Reference(
        name=name, keypoints=rng.normal(size=(t, 21, 3)) * 0.05 + [0.3, 0, 0.1],
        joint_rotations=Rotation.random(t * 16, random_state=seed).as_quat().reshape(t, 16, 4),
        object_pos=np.tile([0, 0, 0.035], (t, 1)), object_quat=np.tile([0, 0, 0, 1.0], (t, 1)),
        object_id=object_id, fps=30.0, meta={} if split is None else {"split": split},
    )


def test_default_corpus_covers_library_with_split(default):
    assert 30 <= len(default) <= 60
    assert default.object_names() == sorted(object_names())
    train, test = default.split("train"), default.split("test")
    assert len(train) + len(test) == len(default) and len(test) >= 0.15 * len(default)
    assert not set(train.names) & set(test.names)
    assert default.split("all") is default
    assert default.info["generator"] == "dexplore.data.synthetic" and "seed" in default.info
    for ref in default:
        assert ref.fps == 30.0 and 3.0 <= ref.duration <= 6.0 and ref.keypoints.dtype == np.float32
    with pytest.raises(ValueError, match="unknown split"):
        default.split("val")


def test_default_corpus_is_small_on_disk(default):
    from dexplore.data import default_corpus_path

    size = sum(p.stat().st_size for p in default_corpus_path().glob("*.npz"))
    assert size < 8e6


def test_content_hash_tracks_data(tmp_path):
    refs = [_ref("a", seed=1), _ref("b", seed=2)]
    c1 = Corpus(tuple(refs), ("train", "test"))
    assert c1.content_hash() == Corpus(tuple(refs), ("train", "test")).content_hash()
    kp = refs[1].keypoints.copy()
    kp[3, 4, 1] += 1e-4
    changed = Corpus((refs[0], refs[1].replace(keypoints=kp)), ("train", "test"))
    assert changed.content_hash() != c1.content_hash()
    assert Corpus(tuple(refs), ("train", "train")).content_hash() != c1.content_hash()


def test_folder_without_index_and_file_list(tmp_path):
    paths = [save_reference(_ref(n, split=s, seed=i), tmp_path / n) for i, (n, s) in enumerate([("a", "test"), ("b", "train"), ("c", None)])]
    c = load_corpus(tmp_path)
    assert c.names == ("a", "b", "c") and c.splits[:2] == ("test", "train") and c.splits[2] in ("train", "test")
    assert len(c.split("test")) + len(c.split("train")) == 3
    listed = load_corpus([paths[1], paths[0]])
    assert listed.names == ("b", "a") and listed.object_names() == ["sphere"]
    assert listed.get("a").num_frames == 8
    with pytest.raises(KeyError):
        listed.get("zzz")


def test_summary_rows(default):
    small = Corpus(default.references[:2], default.splits[:2])
    rows = corpus_summary(small)
    assert [r["sequence"] for r in rows] == list(small.names)
    for row, ref in zip(rows, small):
        assert row["frames"] == ref.num_frames and row["object"] == ref.object_id
        assert row["max_penetration"] < 0.002 and row["no_contact_motion"] == 0.0 and row["passes"]
        assert row["grasp_opposition_deg"] == ref.meta["grasp_quality"]["opposition_deg"] > 120.0
    assert "jitter" not in corpus_summary(small, quality=False)[0]


def test_bad_corpora(tmp_path):
    with pytest.raises(ReferenceError, match="not found"):
        load_corpus(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ReferenceError, match="no reference files"):
        load_corpus(tmp_path / "empty")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "index.json").write_text("{nope")
    with pytest.raises(ReferenceError, match="index.json"):
        load_corpus(bad)
    (bad / "index.json").write_text(json.dumps({"sequences": [{"file": "gone.npz"}]}))
    with pytest.raises(ReferenceError, match="gone.npz"):
        load_corpus(bad)
    dup = tmp_path / "dup"
    save_reference(_ref("a"), dup / "x.npz")
    save_reference(_ref("a"), dup / "y.npz")
    with pytest.raises(ReferenceError, match="duplicate"):
        load_corpus(dup)


def test_default_corpus_grasps_oppose_and_knife_grasps_differ(default):
    from dexplore.data.object_meshes import reference_object_mesh
    from dexplore.data.quality import keypoints_in_object_frame
    from dexplore.data.synthetic.grasp_quality import MIN_OPPOSITION_DEG, reference_grasp_quality

    for ref in default:
        q = reference_grasp_quality(ref, reference_object_mesh(ref))
        assert q.opposition_deg > MIN_OPPOSITION_DEG, (ref.name, q)
        assert ref.meta["grasp_quality"]["opposition_deg"] > MIN_OPPOSITION_DEG
    # the knife's sequences hold it in distinct ways: wrist poses in the object frame
    # (mid-lift, where the hand holds the object rigidly) at least 1 cm or 15 deg apart
    knives = [r for r in default if r.object_id == "knife"]
    assert len(knives) == 3
    poses = []
    for ref in knives:
        lift = ref.meta["phases"]["lift"]
        f = (lift[0] + lift[1]) // 2
        local = keypoints_in_object_frame(ref)[f]
        poses.append((local[0], local[9] - local[0]))
    for i in range(3):
        for j in range(i + 1, 3):
            (pa, da), (pb, db) = poses[i], poses[j]
            angle = np.degrees(np.arccos(np.clip(np.dot(da, db) / np.linalg.norm(da) / np.linalg.norm(db), -1, 1)))
            assert np.linalg.norm(pa - pb) > 0.01 or angle > 15.0, (knives[i].name, knives[j].name)


def test_subset_takes_the_first_n_and_refuses_a_negative_count(default):
    assert default.subset("train", 2).names == default.split("train").names[:2]
    assert default.subset("train", 0).names == default.split("train").names
    with pytest.raises(ValueError, match=r"max_sequences must be >= 0 \(0: all\), got -1"):
        default.subset("train", -1)  # not [:-1], all but the last
