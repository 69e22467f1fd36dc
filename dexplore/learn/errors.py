"""Errors raised by dexplore.learn at its Python boundary."""

from __future__ import annotations


class LearnConfigError(ValueError):
    """A learner config (PPOConfig, RunnerConfig) breaks one of its rules."""


class CheckpointError(ValueError):
    """A checkpoint file or run directory is missing, unreadable or inconsistent."""


class RunFolderError(ValueError):
    """A run folder that cannot serve as asked: it lacks a file the command reads (its config, its
    metrics), it already holds a run a fresh one would mix into, or the flags naming it conflict
    (``--resume`` with ``--overwrite`` or another ``--run-dir``); the message names the folder or
    file and the way out."""
