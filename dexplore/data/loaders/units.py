"""The length unit a loader is told a file uses: "m", "mm", or "auto" (the loader's own rule)."""

from __future__ import annotations

from dexplore.data.reference import ReferenceError

UNITS = ("auto", "m", "mm")


def fixed_unit_scale(unit: str, where: str) -> float | None:
    """Factor from ``unit`` to metres: 1 for "m", 0.001 for "mm", None for "auto" (the caller
    detects the unit); anything else is a one-line ReferenceError naming ``where``."""
    if unit == "m":
        return 1.0
    if unit == "mm":
        return 0.001
    if unit != "auto":
        raise ReferenceError(f"{where}: unit must be 'auto', 'm' or 'mm', got {unit!r}")
    return None
