"""The error of a bad export, manifest or controller input."""

from __future__ import annotations


class DeployError(ValueError):
    """An export folder, its manifest or an input of the control loop is unusable; the message
    names the file or the input and the problem."""
