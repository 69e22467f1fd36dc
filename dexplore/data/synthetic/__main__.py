"""Regenerate or enlarge a synthetic corpus:

    python -m dexplore.data.synthetic --out DIR --per-object N --seed S
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import tyro

from dexplore.data.synthetic.generate import generate_corpus
from dexplore.data.synthetic.noise import MocapNoise


@dataclass
class CorpusArgs:
    """Write a deterministic synthetic MoCap corpus (npz references + index.json)."""

    out: Path
    """Output folder (created)."""
    per_object: int = 3
    """Sequences per object."""
    seed: int = 0
    """Generator seed (same seed, same corpus)."""
    objects: tuple[str, ...] = ()
    """Library objects to use (default: all)."""
    tries: int = 10
    """Grasp candidates tried per object."""
    test_fraction: float = 0.2
    """Share of sequences in the test split."""
    jitter: float = 0.0
    """MoCap-like keypoint jitter std [m] (0 = clean)."""
    penetration_offset: float = 0.0
    """Constant hand offset [m] (0 = clean)."""
    time_offset: int = 0
    """Object lag behind the hand [frames] (0 = clean)."""


def main(argv: list[str] | None = None) -> Path:
    args = tyro.cli(CorpusArgs, args=argv)
    noise = MocapNoise(args.jitter, args.penetration_offset, args.time_offset)
    out = generate_corpus(
        args.out,
        per_object=args.per_object,
        seed=args.seed,
        objects=list(args.objects) or None,
        tries=args.tries,
        test_fraction=args.test_fraction,
        noise=noise,
    )
    print(f"wrote {out}")
    return out


if __name__ == "__main__":
    main()
