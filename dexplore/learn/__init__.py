"""dexplore.learn: the torch learner. PPO (config, models, normalizer, storage, update),
the training runner with checkpoints and exact resume, and multi-process helpers."""

from dexplore.learn.checkpoint import load_checkpoint, save_checkpoint
from dexplore.learn.config import PPOConfig, RunnerConfig
from dexplore.learn.errors import CheckpointError, LearnConfigError
from dexplore.learn.models import ActorCritic, InferencePolicy
from dexplore.learn.normalizer import EmpiricalNormalizer
from dexplore.learn.ppo import PPO
from dexplore.learn.runner import OnPolicyRunner
from dexplore.learn.storage import RolloutStorage

__all__ = ["PPOConfig", "RunnerConfig", "ActorCritic", "InferencePolicy", "EmpiricalNormalizer", "RolloutStorage",
           "PPO", "OnPolicyRunner", "save_checkpoint", "load_checkpoint", "CheckpointError", "LearnConfigError"]
