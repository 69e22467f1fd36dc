"""dexplore_kernels: pure Warp kernels for Dexplore (surface vectors, contacts, frames, rewards,
terminations, reference scopes, observations). No torch, no newton import.

Every public function is a thin wrapper that checks shapes, dtypes and device of preallocated
``wp.array`` arguments and launches; none allocates, so a sequence of calls can be captured in
a CUDA graph.
"""

from .checks import KernelArgumentError
from .contacts import contacts_from_distance, contacts_from_force, contacts_from_list
from .frames import (gather_points, keypoints_from_bodies, points_to_root, rotations_to_root,
                     vectors_to_root, world_bodies)
from .observations import build_observations, obs_dim, observation_layout
from .reference import KeypointMap, ReferenceArrays
from .rewards import ERROR_TERMS, REWARD_TERMS, compute_rewards
from .scopes import (draw_uniforms, sample_start_frames, scope_record, scope_record_rollouts, scope_reset, scope_update,
                     start_weights)
from .surface import surface_vectors, surface_vectors_frames
from .terminations import TERMINATION_CRITERIA, compute_terminations

__all__ = [
    "KernelArgumentError", "ReferenceArrays", "KeypointMap",
    "surface_vectors", "surface_vectors_frames",
    "contacts_from_force", "contacts_from_list", "contacts_from_distance",
    "world_bodies", "keypoints_from_bodies", "points_to_root", "vectors_to_root", "rotations_to_root", "gather_points",
    "REWARD_TERMS", "ERROR_TERMS", "compute_rewards",
    "TERMINATION_CRITERIA", "compute_terminations",
    "scope_reset", "scope_record", "scope_record_rollouts", "scope_update", "start_weights", "sample_start_frames", "draw_uniforms",
    "observation_layout", "obs_dim", "build_observations",
]
