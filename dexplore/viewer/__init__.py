"""dexplore.viewer: rollout records (npz, USD), the viser browser viewer and its streaming
API for training (``LiveViewer``), and the ``dexplore-view`` command."""

from dexplore.viewer.env_recorder import EnvRecorder, corpus_rollouts, make_eval_env, play_policy
from dexplore.viewer.errors import RolloutError
from dexplore.viewer.geometry import SceneGeometry, geometry_from_model, shape_mesh
from dexplore.viewer.live import LiveViewer
from dexplore.viewer.rollout import FORMAT_VERSION, Rollout, load_rollout_npz, save_rollout_npz

__all__ = [
    "EnvRecorder",
    "FORMAT_VERSION",
    "LiveViewer",
    "Rollout",
    "RolloutError",
    "SceneGeometry",
    "corpus_rollouts",
    "geometry_from_model",
    "load_rollout_npz",
    "make_eval_env",
    "play_policy",
    "save_rollout_npz",
    "shape_mesh",
]
