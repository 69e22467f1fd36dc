"""Regenerate or enlarge a synthetic corpus:

    python -m dexplore.data.synthetic --out DIR --per-object N --seed S
    python -m dexplore.data.synthetic --out DIR --preset large --workers 2
"""

from __future__ import annotations

import os
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import tyro

from dexplore.data.npz_fields import earlier_npz_set
from dexplore.data.synthetic.generate import generate_corpus
from dexplore.data.synthetic.noise import MocapNoise
from dexplore.data.synthetic.presets import corpus_preset


@dataclass
class CorpusArgs:
    """Write a deterministic synthetic MoCap corpus (npz references + index.json)."""

    out: Path
    """Output folder (created)."""
    preset: Literal["default", "large"] | None = None
    """``default``: 3 sequences of each library object; ``large``: 8 of each library and
    family object, 560 over 70 shapes, the last object of each family held out as the split
    ``unseen_objects`` (see ``dexplore.data.synthetic.presets``). Explicit --objects,
    --unseen-objects and --per-object replace the preset's."""
    per_object: int | None = None
    """Sequences per object (default: the preset's, else 3)."""
    seed: int = 0
    """Generator seed (same seed, same corpus)."""
    objects: tuple[str, ...] = ()
    """Library or family objects to use (default: the preset's, else the library)."""
    unseen_objects: tuple[str, ...] = ()
    """Objects (among --objects) whose sequences form the split unseen_objects."""
    workers: int = 1
    """Processes synthesising objects in parallel (same corpus for any count)."""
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
    overwrite: bool = False
    """Replace the corpus (its ``*.npz`` and ``index.json``) already in --out, once the new
    one is written in full."""


def main(argv: list[str] | None = None, prog: str = "python -m dexplore.data.synthetic") -> Path:
    """Generate the corpus the arguments ``argv`` ask for (``prog`` names the command in --help and in its messages)."""
    args = tyro.cli(CorpusArgs, prog=prog, args=argv)
    noise = MocapNoise(args.jitter, args.penetration_offset, args.time_offset)
    preset = corpus_preset(args.preset) if args.preset else None
    objects = list(args.objects) or (list(preset.objects) if preset else None)
    unseen = list(args.unseen_objects) or (list(preset.unseen_objects) if preset and not args.objects else [])
    per_object = args.per_object or (preset.per_object if preset else 3)
    from dexplore.data.object_meshes import known_object_names

    unknown = [o for o in (objects or []) if o not in known_object_names()]
    if unknown or args.workers < 1:
        what = f"unknown objects {', '.join(unknown)}" if unknown else "--workers must be >= 1"
        print(f"{prog}: error: {what}", file=sys.stderr)
        raise SystemExit(2)
    earlier, listing = earlier_npz_set(args.out, "index.json")
    if earlier and not args.overwrite:
        print(f"{prog}: error: {args.out}: already holds a corpus ({listing}): pass --overwrite to "
              f"replace it, or another --out", file=sys.stderr)
        raise SystemExit(2)
    # written beside --out, then moved in: a failed or interrupted run leaves the earlier corpus whole
    staging = args.out.resolve().parent / f".{args.out.resolve().name}.partial-{os.getpid()}"
    try:
        generate_corpus(
            staging,
            per_object=per_object,
            seed=args.seed,
            objects=objects,
            tries=args.tries,
            test_fraction=args.test_fraction,
            noise=noise,
            unseen_objects=unseen,
            workers=args.workers,
            preset=args.preset,
            progress=True,
        )
    except (ValueError, RuntimeError) as exc:  # bad arguments; an object no grasp was found for
        print(f"{prog}: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    finally:
        if not (staging / "index.json").is_file():
            shutil.rmtree(staging, ignore_errors=True)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    for f in earlier:
        f.unlink()
    for f in sorted(staging.iterdir()):
        f.replace(out / f.name)
    staging.rmdir()
    if earlier:
        print(f"{prog}: --overwrite: replaced the {len(earlier)} files of the earlier corpus in {out}")
    print(f"wrote {out}")
    return out


if __name__ == "__main__":
    main()
