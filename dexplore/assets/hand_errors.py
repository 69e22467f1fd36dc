"""The error every hand-loading step raises on bad input (spec file, model file, spec
values), so that the model-file reader and the spec need not import each other."""

from __future__ import annotations

__all__ = ["HandSpecError"]


class HandSpecError(ValueError):
    """A hand spec or hand model file is malformed; the message names the file."""
