"""Named corpus sizes for ``dexplore-corpus --preset``.

``default`` is the bundled quickstart corpus (3 sequences of each of the 15 library objects).
``large`` holds 8 sequences of each of the 15 library objects and the 55 family objects
(:mod:`dexplore.assets.object_families`), 560 in all over 70 shapes: the last member of each
of the 11 families is held out (split ``unseen_objects``, 88 sequences) and the other 59
objects' 472 sequences are split 80 / 20 into ``train`` (378) and ``test`` (94, unseen
sequences of seen objects).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["CorpusPreset", "PRESETS", "corpus_preset"]


@dataclass(frozen=True)
class CorpusPreset:
    """What a preset fixes: objects (in corpus order), sequences per object, held-out objects."""

    objects: tuple[str, ...]
    per_object: int
    unseen_objects: tuple[str, ...] = ()


def _default() -> CorpusPreset:
    from dexplore.assets.objects import object_names

    return CorpusPreset(tuple(object_names()), 3)


def _large() -> CorpusPreset:
    from dexplore.assets.object_families import UNSEEN_OBJECTS
    from dexplore.assets.objects import known_object_names

    return CorpusPreset(tuple(known_object_names()), 8, UNSEEN_OBJECTS)


PRESETS = {"default": _default, "large": _large}
"""Preset name -> its builder."""


def corpus_preset(name: str) -> CorpusPreset:
    """The preset ``name``.

    Raises:
        ValueError: an unknown name.
    """
    if name not in PRESETS:
        raise ValueError(f"unknown corpus preset {name!r}; known: {', '.join(PRESETS)}")
    return PRESETS[name]()
