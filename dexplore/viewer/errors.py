"""The error type of the viewer layer (rollout records, their files and exports)."""

from __future__ import annotations

__all__ = ["RolloutError"]


class RolloutError(ValueError):
    """A rollout (in memory or in a file) with inconsistent or missing data; the message
    names the file (when there is one) and the problem."""
