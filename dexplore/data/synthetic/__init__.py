"""Synthetic MoCap: a MANO-proportioned hand model, grasp synthesis on library meshes, and
approach-grasp-lift-move-place-release sequences, deterministic from a seed.

Regenerate a corpus with ``python -m dexplore.data.synthetic --out DIR --per-object N --seed S``.
"""

from dexplore.data.synthetic.generate import GENERATOR_VERSION, assign_splits, generate_corpus, generate_object_sequences
from dexplore.data.synthetic.grasp import Grasp, GraspCandidate, close_hand, select_grasps, synthesize_grasps
from dexplore.data.synthetic.grasp_quality import GraspQuality, grasp_quality, reference_grasp_quality
from dexplore.data.synthetic.hand_model import FINGERS, RIGHT_HAND, HandModel, hand_fk
from dexplore.data.synthetic.motion import PHASES, synthesize_sequence
from dexplore.data.synthetic.noise import MocapNoise, apply_noise

__all__ = [
    "GENERATOR_VERSION",
    "assign_splits",
    "generate_corpus",
    "generate_object_sequences",
    "Grasp",
    "GraspCandidate",
    "close_hand",
    "synthesize_grasps",
    "select_grasps",
    "GraspQuality",
    "grasp_quality",
    "reference_grasp_quality",
    "FINGERS",
    "RIGHT_HAND",
    "HandModel",
    "hand_fk",
    "PHASES",
    "synthesize_sequence",
    "MocapNoise",
    "apply_noise",
]
