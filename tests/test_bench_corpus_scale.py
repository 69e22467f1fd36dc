"""experiments/bench_corpus_scale.py on the CPU: 2 worlds over corpora of 4 and 8 sequences of the
bundled corpus (8 = the 4-sequence base x2), 2 steps each. The JSON has a row per size, the
bank's device bytes are exactly those of its arrays' shapes and dtypes and grow linearly with N,
the repeated copies are distinct bank entries, and the step times are positive. (The figure
itself is a GPU measurement; no timing is asserted.)"""

import json

import numpy as np

from dexplore.data.corpus import load_corpus
from experiments.bench_corpus_scale import corpus_of_size, main

# bytes per (sequence, frame) of the bank (dexplore_kernels.ReferenceArrays), 21 MANO keypoints:
# keypoints and surf_vec vec3, wrist_rot quat, obj_pose transform, surf_dist and contact float32,
# manip int32; plus one int32 length per sequence
_PER_FRAME = 21 * 12 + 16 + 28 + 21 * 12 + 21 * 4 + 21 * 4 + 4
_PER_SEQUENCE = 4


def test_copies_of_the_base_are_distinct_sequences():
    base = load_corpus().split("train")
    base = type(base)(base.references[:4], base.splits[:4], base.info)
    c, how, copies = corpus_of_size(base, 10)
    assert len(c) == 10 and len(set(c.names)) == 10 and copies == 3
    assert c.names[:4] == base.names and c.names[4] == f"{base.names[0]}~copy1" and c.names[9] == f"{base.names[1]}~copy2"
    assert how == "10 = the 4-sequence base x2 + its first 2, each copy a distinct bank entry"
    assert np.array_equal(c.references[4].keypoints, base.references[0].keypoints)  # the same data, another name
    assert c.references[4].object_id == base.references[0].object_id
    small, how, copies = corpus_of_size(base, 3)
    assert small.names == base.names[:3] and copies == 1 and how == "the first 3 of the 4-sequence base"


def test_bench_corpus_scale_cpu(tmp_path):
    out = tmp_path / "bcs.json"
    main(["--device", "cpu", "--worlds", "2", "--sizes", "4", "8", "--base", "4", "--steps", "2", "--out", str(out)])
    rows = json.loads(out.read_text())
    assert [r["sequences"] for r in rows] == [4, 8]
    f = rows[0]["frames_max"]
    assert rows[1]["frames_max"] == f  # the same base, repeated: the same padding
    for r in rows:
        n = r["sequences"]
        assert r["bank_bytes"] == n * (f * _PER_FRAME + _PER_SEQUENCE), r["bank_bytes_by_array"]
        assert r["bank_bytes_by_array"]["keypoints"] == n * f * 21 * 12
        assert r["bank_bytes"] == sum(r["bank_bytes_by_array"].values())
        assert r["per_sequence_bytes"] > r["bank_bytes"]  # cache and scopes come on top
        assert r["worlds"] == 2 and len(r["step_s_all"]) == 2 and min(r["step_s_all"]) > 0
        assert r["step_s_median"] > 0 and r["build_s"] > 0 and r["memory_after_steps"]["process_rss_bytes"] > 0
    assert rows[1]["bank_bytes"] == 2 * rows[0]["bank_bytes"]
    if rows[0]["cache_scale_bins"] == rows[1]["cache_scale_bins"]:  # the start cache has a slot per scale bin
        assert rows[1]["per_sequence_bytes"] == 2 * rows[0]["per_sequence_bytes"]
    assert rows[0]["base_copies"] == 1 and rows[1]["base_copies"] == 2
    assert rows[1]["corpus_made_as"] == "8 = the 4-sequence base x2, each copy a distinct bank entry"
