"""dexplore.assets"""

# hands (robot hand specs, registry, MANO wrist frame)
from dexplore.assets.hand_mano import mano_wrist_frame
from dexplore.assets.hand_spec import HandSpec, HandSpecError, Keypoint, MimicJoint
from dexplore.assets.hands import hand_names, hand_summary, load_hand

__all__ = list(globals().get("__all__", [])) + [  # others append the same way
    "HandSpec", "HandSpecError", "Keypoint", "MimicJoint",
    "hand_names", "hand_summary", "load_hand", "mano_wrist_frame",
]
