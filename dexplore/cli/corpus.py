"""``dexplore-corpus``: regenerate or enlarge the synthetic MoCap corpus
(see ``python -m dexplore.data.synthetic --help``); ``--preset large`` writes 560 sequences
over 70 shapes with the splits train, test and unseen_objects (``dexplore/data/FORMAT.md``)."""

from __future__ import annotations

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    from dexplore.data.synthetic.__main__ import main as generate

    generate(argv, prog="dexplore-corpus")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
