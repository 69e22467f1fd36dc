"""A corpus: the set of references the environment trains and evaluates on.

On disk a corpus is a folder of reference ``.npz`` files, optionally with ``index.json``
(written by the synthetic generator) giving each sequence's file and split. Without an
index, a sequence's split is ``meta["split"]`` if present, else a stable hash of its name
(1 in 5 go to "test").

Splits: ``train``; ``test``, held-out sequences of objects that ``train`` also holds; and
``unseen_objects``, sequences of objects that no ``train`` or ``test`` sequence uses (only
corpora built with held-out objects have it, e.g. ``dexplore-corpus --preset large``).
``all`` selects every sequence."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from dexplore.data.reference import Reference, ReferenceError, load_reference

__all__ = ["SEQUENCE_SPLITS", "SPLITS", "Corpus", "load_corpus", "load_run_corpus", "corpus_summary", "default_corpus_path"]

SEQUENCE_SPLITS = ("train", "test", "unseen_objects")
"""The split a sequence can belong to."""
SPLITS = SEQUENCE_SPLITS + ("all",)
"""The names :meth:`Corpus.split` accepts."""


def default_corpus_path() -> Path:
    """The bundled default corpus folder."""
    import dexplore_assets

    return dexplore_assets.ROOT / "corpus" / "default"


def _hash_split(name: str) -> str:
    return "test" if int(hashlib.sha1(name.encode()).hexdigest()[:8], 16) % 5 == 0 else "train"


@dataclass(frozen=True, eq=False)
class Corpus:
    """An ordered set of references with a train/test split."""

    references: tuple[Reference, ...]
    """The sequences, in a stable order."""
    splits: tuple[str, ...] = ()
    """Split of each reference (one of :data:`SEQUENCE_SPLITS`), parallel to ``references``; empty =
    derived from each reference (``meta["split"]`` or the name hash)."""
    info: dict[str, Any] = field(default_factory=dict)
    """The index.json content (generator, seed, ...) when there was one."""

    def __post_init__(self) -> None:
        refs = tuple(self.references)
        object.__setattr__(self, "references", refs)
        splits = tuple(self.splits) or tuple(str(r.meta.get("split", _hash_split(r.name))) for r in refs)
        if len(splits) != len(refs):
            raise ValueError(f"Corpus: {len(splits)} splits for {len(refs)} references")
        bad = sorted({s for s in splits if s not in SEQUENCE_SPLITS})
        if bad:
            raise ValueError(f"Corpus: unknown split names {bad} (use {', '.join(map(repr, SEQUENCE_SPLITS))})")
        names = [r.name for r in refs]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"Corpus: duplicate sequence names {dup}")
        object.__setattr__(self, "splits", splits)

    def __len__(self) -> int:
        return len(self.references)

    def __iter__(self):
        return iter(self.references)

    def __getitem__(self, i: int) -> Reference:
        return self.references[i]

    @property
    def names(self) -> tuple[str, ...]:
        """Sequence names, in order."""
        return tuple(r.name for r in self.references)

    def split(self, name: str) -> "Corpus":
        """The sub-corpus ``"train"``, ``"test"``, ``"unseen_objects"`` or ``"all"``."""
        if name not in SPLITS:
            raise ValueError(f"unknown split {name!r}; expected one of {SPLITS}")
        if name == "all":
            return self
        return self._take([i for i, s in enumerate(self.splits) if s == name])

    def subset(self, split: str, max_sequences: int = 0, names: Sequence[str] = ()) -> "Corpus":
        """The sequences of the split ``split``: those called ``names`` only (kept in corpus
        order; empty: all of them), then the first ``max_sequences`` of these (0: all).

        Raises:
            ReferenceError: the split holds no sequence, or a name is not one of its sequences.
        """
        if max_sequences < 0:  # a slice [:-1] would silently drop the last sequence
            raise ValueError(f"max_sequences must be >= 0 (0: all), got {max_sequences}")
        c = self.split(split)
        if names:
            have = set(c.names)
            missing = [n for n in names if n not in have]
            if missing:
                everywhere = set(self.names)
                others = [n for n in missing if n in everywhere]
                where = f" ({', '.join(others)} in another split)" if others else ""
                raise ReferenceError(f"no sequence {', '.join(map(repr, missing))} in the {split!r} split{where}; "
                                     f"its sequences: {', '.join(c.names) or 'none'}")
            wanted = set(names)
            c = c._take([i for i, n in enumerate(c.names) if n in wanted])
        if max_sequences and len(c) > max_sequences:
            c = c._take(list(range(max_sequences)))
        if len(c) == 0:
            raise ReferenceError(f"the corpus has no {split!r} sequences")
        return c

    def _take(self, keep: list[int]) -> "Corpus":
        """The sequences at the indices ``keep``, in that order (a subclass keeps its own
        per-sequence fields by overriding it)."""
        return Corpus(tuple(self.references[i] for i in keep), tuple(self.splits[i] for i in keep), self.info)

    def object_names(self) -> list[str]:
        """Distinct object ids used, sorted."""
        return sorted({r.object_id for r in self.references})

    def get(self, name: str) -> Reference:
        """The reference called ``name``."""
        for r in self.references:
            if r.name == name:
                return r
        raise KeyError(f"no sequence {name!r} in the corpus")

    def content_hash(self) -> str:
        """SHA-256 (hex) over every sequence's name, side, fps, object id, split and arrays,
        in order: equal hashes mean the same training data (for run provenance)."""
        h = hashlib.sha256()
        for ref, split in zip(self.references, self.splits):
            h.update(f"{ref.name}|{ref.side}|{ref.fps!r}|{ref.object_id}|{split}|{ref.num_frames}".encode())
            for a in (ref.keypoints, ref.joint_rotations, ref.object_pos, ref.object_quat):
                h.update(np.ascontiguousarray(a, dtype=np.float32).tobytes())
        return h.hexdigest()


def load_corpus(
    path: str | Path | Sequence[str | Path] | None = None, *, known_objects: Iterable[str] | None = None
) -> Corpus:
    """Load a corpus.

    Args:
        path: ``None`` = the bundled default (``dexplore_assets.ROOT / "corpus" / "default"``);
            a folder (with ``index.json``: its files and splits; without: every ``*.npz``,
            sorted); or a list of reference files.
        known_objects: object names accepted as ``object_id`` (passed to
            :func:`load_reference`); ``None`` = the library and the family objects
            (:func:`dexplore.assets.objects.known_object_names`).
    Raises:
        ReferenceError: a missing folder or file, an empty corpus, a bad index or a bad
            reference (the message names the file).
    """
    if path is None:
        path = default_corpus_path()
    if isinstance(path, (str, Path)):
        folder = Path(path)
        if not folder.is_dir():
            raise ReferenceError(f"{folder}: corpus folder not found")
        index_path = folder / "index.json"
        if index_path.is_file():
            try:
                info = json.loads(index_path.read_text())
                rows = info["sequences"]
                files = [folder / row["file"] for row in rows]
                splits = tuple(row.get("split", "train") for row in rows)
            except (json.JSONDecodeError, KeyError, TypeError) as exc:
                raise ReferenceError(f"{index_path}: bad corpus index ({exc!r})") from None
        else:
            info, files, splits = {}, sorted(folder.glob("*.npz")), ()
        where = str(folder)
    else:
        info, files, splits, where = {}, [Path(p) for p in path], (), "file list"
    if not files:
        raise ReferenceError(f"{where}: corpus holds no reference files")
    if known_objects is None:
        from dexplore.assets.objects import known_object_names

        known_objects = known_object_names()
    refs = tuple(load_reference(f, known_objects=known_objects) for f in files)
    try:
        return Corpus(refs, splits, info)
    except ValueError as exc:
        raise ReferenceError(f"{where}: {exc}") from None


def load_run_corpus(corpus: str | Path | None, references: Sequence[str | Path] = ()) -> Corpus:
    """The corpus a run trains on (`TrainConfig.corpus` / ``.references``): the reference files
    ``references`` when given, else the corpus folder ``corpus`` (None: the bundled default)."""
    return load_corpus(list(references) if references else corpus)


def corpus_summary(corpus: Corpus, *, quality: bool = True, smoothing: float = 0.0) -> list[dict[str, Any]]:
    """One row per sequence: sequence, frames, duration [s], object, split, side, fps and
    (``quality=True``) the :class:`~dexplore.data.quality.QualityReport` figures and a
    ``passes`` flag under the default thresholds (measured after Gaussian ``smoothing`` [s],
    0: none); ``grasp_opposition_deg`` where the sequence meta has a ``grasp_quality``
    (synthetic sequences)."""
    from dexplore.data.object_meshes import reference_object_mesh
    from dexplore.data.quality import quality_report

    rows = []
    for ref, split in zip(corpus.references, corpus.splits):
        row: dict[str, Any] = {
            "sequence": ref.name,
            "frames": ref.num_frames,
            "duration": round(ref.duration, 3),
            "object": ref.object_id,
            "split": split,
            "side": ref.side,
            "fps": ref.fps,
        }
        grasp_q = ref.meta.get("grasp_quality") if isinstance(ref.meta, dict) else None
        if isinstance(grasp_q, dict) and "opposition_deg" in grasp_q:
            row["grasp_opposition_deg"] = grasp_q["opposition_deg"]  # synthetic sequences only
        if quality:
            rep = quality_report(ref, reference_object_mesh(ref), smoothing=smoothing)
            row.update({k: v for k, v in rep.as_row().items() if k not in ("name", "frames")})
            row["passes"] = rep.passes()
        rows.append(row)
    return rows
