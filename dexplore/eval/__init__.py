"""Evaluation: the paper's Table 1 metrics and deterministic evaluation rollouts (``metrics``,
``rollout``), and the analyses built on them: where failed rollouts stop (``phases``), several
policies per sequence (``per_sequence``), hand tracking per phase (``tracking``), evaluation with
the training noise (``noisy``) and the training env replayed (``train_replay``)."""

from .metrics import SuccessCriteria, aggregate, frame_errors, quat_angle, sequence_result

__all__ = ["SuccessCriteria", "aggregate", "frame_errors", "quat_angle", "sequence_result"]
