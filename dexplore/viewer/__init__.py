"""dexplore.viewer: rollout records (npz, USD), the viser browser viewer and its streaming
API for training (``LiveViewer``), and the ``dexplore-view`` command."""

from dexplore.viewer.errors import RolloutError
from dexplore.viewer.geometry import SceneGeometry, geometry_from_model, shape_mesh
from dexplore.viewer.rollout import FORMAT_VERSION, Rollout, load_rollout_npz, save_rollout_npz

__all__ = [
    "FORMAT_VERSION",
    "Rollout",
    "RolloutError",
    "SceneGeometry",
    "geometry_from_model",
    "load_rollout_npz",
    "save_rollout_npz",
    "shape_mesh",
]
