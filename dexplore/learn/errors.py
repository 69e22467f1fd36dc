"""Errors raised by dexplore.learn at its Python boundary."""

from __future__ import annotations


class LearnConfigError(ValueError):
    """A learner config (PPOConfig, RunnerConfig) breaks one of its rules."""


class CheckpointError(ValueError):
    """A checkpoint file or run directory is missing, unreadable or inconsistent."""
