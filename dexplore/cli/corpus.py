"""``dexplore-corpus``: regenerate or enlarge the synthetic MoCap corpus
(see ``python -m dexplore.data.synthetic --help``)."""

from __future__ import annotations

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    from dexplore.data.synthetic.__main__ import main as generate

    generate(argv)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
