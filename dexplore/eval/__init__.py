"""Evaluation: the paper's Table 1 metrics and deterministic evaluation rollouts."""

from .metrics import SuccessCriteria, aggregate, frame_errors, quat_angle, sequence_result

__all__ = ["SuccessCriteria", "aggregate", "frame_errors", "quat_angle", "sequence_result"]
