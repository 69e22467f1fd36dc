"""dexplore.assets"""

# hands (robot hand specs, registry, MANO wrist frame)
from dexplore.assets.hand_mano import mano_wrist_frame
from dexplore.assets.hand_errors import HandSpecError
from dexplore.assets.hand_spec import HandSpec, Keypoint, MimicJoint
from dexplore.assets.hands import hand_names, hand_summary, load_hand

__all__ = list(globals().get("__all__", [])) + [  # others append the same way
    "HandSpec", "HandSpecError", "Keypoint", "MimicJoint",
    "hand_names", "hand_summary", "load_hand", "mano_wrist_frame",
]

# objects (procedural library, user meshes, CoACD hulls)
from dexplore.assets.convex import convex_decompose
from dexplore.assets.meshes import MeshError, load_mesh
from dexplore.assets.objects import (
    ObjectAsset, load_object, object_library, object_mesh, object_names, object_summary,
)

__all__ += [
    "MeshError", "ObjectAsset", "convex_decompose", "load_mesh", "load_object",
    "object_library", "object_mesh", "object_names", "object_summary",
]
