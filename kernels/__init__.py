"""dexplore_kernels: pure Warp kernels for Dexplore (surface vectors, contacts, frames, per-world
joint state and masks, rewards, terminations, reference scopes, observations, depth cameras and
point clouds, the vision student's observation). No torch, no
newton import. These are the kernels the dexplore env and its world run every step.

Every public function is a thin wrapper that checks shapes, dtypes and device of preallocated
``wp.array`` arguments and launches; none allocates, so a sequence of calls can be captured in
a CUDA graph.
"""

from .camera_noise import corrupt_depth, jitter_camera_poses
from .checks import KernelArgumentError
from .contacts import contacts_from_mujoco
from .depth import (LABEL_EMPTY, LABEL_HAND, LABEL_OBJECT, depth_to_points, mesh_depth, pinhole_rays,
                    sample_camera_poses)
from .frames import body_poses, keypoints_from_bodies, world_bodies
from .joint_tracking import build_strict_observations, joint_tracking_reward, strict_observation_layout
from .points import farthest_points, points_to_root
from .observations import build_observations, obs_dim, observation_layout
from .reference import KeypointMap, ReferenceArrays
from .rewards import ERROR_TERMS, REWARD_TERMS, compute_rewards
from .student_obs import (POINTS_FRAMES, STUDENT_OBS_VERSION, draw_goal_mask, gather_columns, student_layout,
                          student_proprio)
from .scopes import (draw_uniforms, sample_start_frames, scope_record, scope_record_rollouts, scope_reset, scope_update,
                     start_weights)
from .surface import surface_vectors, surface_vectors_frames
from .terminations import TERMINATION_CRITERIA, compute_terminations
from .worlds import check_divergence, gather_joints, world_flags_to_global_mask, world_flags_to_mask

__all__ = [
    "KernelArgumentError", "ReferenceArrays", "KeypointMap",
    "surface_vectors", "surface_vectors_frames",
    "contacts_from_mujoco",
    "world_bodies", "keypoints_from_bodies", "body_poses",
    "gather_joints", "check_divergence", "world_flags_to_mask", "world_flags_to_global_mask",
    "REWARD_TERMS", "ERROR_TERMS", "compute_rewards", "joint_tracking_reward",
    "strict_observation_layout", "build_strict_observations",
    "TERMINATION_CRITERIA", "compute_terminations",
    "scope_reset", "scope_record", "scope_record_rollouts", "scope_update", "start_weights", "sample_start_frames", "draw_uniforms",
    "observation_layout", "obs_dim", "build_observations",
    "pinhole_rays", "sample_camera_poses", "depth_to_points", "mesh_depth", "LABEL_EMPTY", "LABEL_OBJECT", "LABEL_HAND",
    "corrupt_depth", "jitter_camera_poses",
    "farthest_points", "points_to_root",
    "POINTS_FRAMES", "STUDENT_OBS_VERSION", "student_layout", "student_proprio", "gather_columns", "draw_goal_mask",
]
