"""Deterministic synthetic MoCap corpus: grasps + motions for library and family objects.

Splits: the sequences of the held-out objects (``unseen_objects``) form the split
``unseen_objects``; the rest are shuffled into ``train`` and ``test`` (unseen sequences of
seen objects) by :func:`assign_splits`."""

from __future__ import annotations

import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from dexplore.data.object_meshes import library_object_names, resolve_object_mesh
from dexplore.data.reference import FORMAT_VERSION, Reference, save_reference
from dexplore.data.synthetic.grasp import select_grasps, synthesize_grasps
from dexplore.data.synthetic.motion import synthesize_sequence
from dexplore.data.synthetic.noise import MocapNoise, apply_noise

__all__ = ["GENERATOR_VERSION", "generate_object_sequences", "generate_corpus", "assign_splits", "plan_corpus"]

GENERATOR_VERSION = 2
"""Bumped whenever the same seed would give different sequences."""
ROUNDS = 4
"""Most rounds of grasp candidates per object."""


def generate_object_sequences(
    object_name: str,
    count: int,
    seed: int,
    *,
    tries: int = 10,
    fps: float = 30.0,
    noise: MocapNoise | None = None,
) -> list[Reference]:
    """``count`` sequences of one library object, deterministic in (object_name, seed).

    Grasps are the best opposing grasps among rounds of ``tries`` random candidates (up to
    ``ROUNDS`` rounds until ``count`` distinct ones are found; reused with new motions when
    there are still fewer)."""
    mesh = resolve_object_mesh(object_name)
    rest_height = float(-mesh.bounds[0, 2])
    # per-object stream: adding objects or sequences never changes another object's data
    key = [seed, *object_name.encode()]
    rng = np.random.default_rng(np.random.SeedSequence(key))
    grasps = []
    for _ in range(ROUNDS):  # thin or holed objects can need more candidates
        grasps = select_grasps(grasps + synthesize_grasps(mesh, rest_height, rng, count, tries=max(tries, count)), count)
        if len(grasps) >= count:
            break
    if not grasps:
        raise RuntimeError(f"no opposing grasp found for object {object_name!r} in {ROUNDS} x {tries} tries; raise tries")
    out = []
    for i in range(count):
        ref = synthesize_sequence(sequence_name(object_name, i), object_name, rest_height, grasps[i % len(grasps)], rng, fps=fps)
        meta = dict(ref.meta, generator="dexplore.data.synthetic", generator_version=GENERATOR_VERSION, seed=seed)
        ref = ref.replace(meta=meta)
        if noise is not None and noise.enabled:
            ref = apply_noise(ref, noise, rng)
        out.append(ref)
    return out


def assign_splits(names: list[str], seed: int, test_fraction: float = 0.2) -> dict[str, str]:
    """Sequence name -> "train"/"test": a seeded shuffle, round(test_fraction * N) test
    sequences (at least one when N >= 2)."""
    names = sorted(names)
    n_test = int(round(test_fraction * len(names)))
    if len(names) >= 2:
        n_test = min(max(n_test, 1), len(names) - 1)
    order = np.random.default_rng(np.random.SeedSequence([seed, 7])).permutation(len(names))
    test = {names[i] for i in order[:n_test]}
    return {n: ("test" if n in test else "train") for n in names}


def sequence_name(object_name: str, i: int) -> str:
    """Name of sequence ``i`` of an object (also its file's stem)."""
    return f"{object_name}_{i:03d}"


def plan_corpus(
    objects: list[str], per_object: int, seed: int, test_fraction: float = 0.2,
    unseen_objects: list[str] | tuple[str, ...] = (),
) -> dict[str, str]:
    """Sequence name -> split of the corpus :func:`generate_corpus` writes, in its order,
    without synthesising anything: ``unseen_objects`` (which must be among ``objects``) give
    ``"unseen_objects"``, the other objects' sequences :func:`assign_splits`.

    Raises:
        ValueError: an unseen object not in ``objects``, a repeated object, or no seen object.
    """
    unseen = set(unseen_objects)
    if unseen - set(objects):
        raise ValueError(f"unseen objects {sorted(unseen - set(objects))} are not among the corpus objects")
    if len(set(objects)) != len(objects):
        raise ValueError("an object is listed twice")
    if unseen and unseen >= set(objects):
        raise ValueError("every object is held out: no train sequence would remain")
    seen = [sequence_name(o, i) for o in objects if o not in unseen for i in range(per_object)]
    splits = assign_splits(seen, seed, test_fraction)
    return {sequence_name(o, i): ("unseen_objects" if o in unseen else splits[sequence_name(o, i)])
            for o in objects for i in range(per_object)}


def _object_job(job: tuple) -> tuple[list[Reference], float]:
    name, per_object, seed, tries, fps, noise = job
    start = time.process_time()
    refs = generate_object_sequences(name, per_object, seed, tries=tries, fps=fps, noise=noise)
    return refs, time.process_time() - start


def generate_corpus(
    out: str | Path,
    *,
    per_object: int = 3,
    seed: int = 0,
    objects: list[str] | None = None,
    tries: int = 10,
    test_fraction: float = 0.2,
    fps: float = 30.0,
    noise: MocapNoise | None = None,
    unseen_objects: list[str] | tuple[str, ...] = (),
    workers: int = 1,
    preset: str | None = None,
    progress: bool = False,
) -> Path:
    """Write ``per_object`` sequences per object (default: the whole library) to ``out``
    as ``<name>.npz`` plus ``index.json`` (seed, versions, splits; see :func:`plan_corpus`).
    ``workers`` > 1 synthesises objects in that many processes (same output: every object
    draws from its own seeded stream). ``preset`` is only recorded in the index. ``progress``
    prints a line to stderr as each object's sequences are done. Returns ``out``."""
    out = Path(out)
    objects = list(objects) if objects else library_object_names()
    plan = plan_corpus(objects, per_object, seed, test_fraction, unseen_objects)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(name, per_object, seed, tries, fps, noise) for name in objects]
    pool = ProcessPoolExecutor(workers) if workers > 1 else None
    refs, start = [], time.perf_counter()
    try:
        for k, (seqs, cpu_s) in enumerate(pool.map(_object_job, jobs) if pool else map(_object_job, jobs)):
            refs += seqs
            if progress:
                print(f"dexplore-corpus: {k + 1}/{len(jobs)} {jobs[k][0]}: {len(seqs)} sequences, "
                      f"{cpu_s:.0f} s CPU ({time.perf_counter() - start:.0f} s so far)", file=sys.stderr, flush=True)
    finally:
        if pool:
            pool.shutdown(cancel_futures=True)
    splits = {r.name: plan[r.name] for r in refs}
    rows = []
    for ref in refs:
        ref = ref.replace(meta=dict(ref.meta, split=splits[ref.name]))
        path = save_reference(ref, out / f"{ref.name}.npz")
        rows.append({"name": ref.name, "file": path.name, "object": ref.object_id, "frames": ref.num_frames, "split": splits[ref.name]})
    index = {
        "format": "dexplore-corpus",
        "format_version": FORMAT_VERSION,
        "generator": "dexplore.data.synthetic",
        "generator_version": GENERATOR_VERSION,
        "seed": seed,
        "per_object": per_object,
        "tries": tries,
        "fps": fps,
        "test_fraction": test_fraction,
        "noise": None if noise is None or not noise.enabled else vars(noise),
        "sequences": rows,
    }
    if unseen_objects or preset not in (None, "default"):
        # absent from corpora without held-out objects, so the default index stays as it was
        index["unseen_objects"] = sorted(unseen_objects)
        index["preset"] = preset
    (out / "index.json").write_text(json.dumps(index, indent=1) + "\n")
    return out
