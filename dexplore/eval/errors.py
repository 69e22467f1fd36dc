"""The error type of the evaluation layer's inputs (per-sequence tables, scope states)."""

from __future__ import annotations

__all__ = ["EvalInputError"]


class EvalInputError(ValueError):
    """An evaluation input (a per-sequence CSV, a checkpoint's env state) that is missing or
    malformed; the message names the file and the problem."""
