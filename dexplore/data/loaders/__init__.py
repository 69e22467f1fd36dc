"""Dataset loaders: GRAB, TACO (both need user-supplied MANO model files), MANO vertices or
joints without MANO files (``mano_points``) and the generic dexplore reference format."""

from dexplore.data.loaders.grab import GrabSequence, load_grab, read_grab
from dexplore.data.loaders.mano import ManoUnavailableError, mano_forward, mano_model_file
from dexplore.data.loaders.mano_points import keypoints_from_mano_points, reference_from_mano_points
from dexplore.data.loaders.taco import load_taco, read_taco_hand, read_taco_object
from dexplore.data.reference import load_reference as load_generic

__all__ = [
    "GrabSequence",
    "load_grab",
    "read_grab",
    "ManoUnavailableError",
    "mano_forward",
    "mano_model_file",
    "load_taco",
    "read_taco_hand",
    "read_taco_object",
    "load_generic",
    "keypoints_from_mano_points",
    "reference_from_mano_points",
]
