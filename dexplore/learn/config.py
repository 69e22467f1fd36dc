"""Configs of the PPO learner and its training loop (frozen dataclasses; tyro reads the
field docstrings as --help)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

from dexplore.learn.errors import LearnConfigError


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyper-parameters (defaults: rsl_rl's, network: the paper's teacher size)."""

    num_steps_per_env: int = 24
    """Rollout length T: control steps collected per env between two updates."""
    num_learning_epochs: int = 5
    """Passes over the rollout per update."""
    num_mini_batches: int = 4
    """Mini-batches per epoch; must divide num_steps_per_env * num_envs."""
    clip_param: float = 0.2
    """PPO ratio clip epsilon (also the value clip's half-width, scaled by ``value_clip_scale``)."""
    gamma: float = 0.99
    """Discount factor per control step."""
    lam: float = 0.95
    """GAE lambda."""
    value_loss_coef: float = 1.0
    """Weight of the value loss in the total loss."""
    entropy_coef: float = 0.005
    """Weight of the entropy bonus (subtracted from the loss); 0 trains without it (--ppo.entropy-coef 0).
    With the learned std and actions clamped to [-1, 1], the bonus is the one term that raises
    the std on a channel whose mean sits past the clamp, where the noise no longer changes the
    applied action: the 1680-s H100 run's std grew 0.50 -> 0.74 (issue 31)."""
    bounds_loss_coef: float = 0.0
    """Weight of the bounds loss on the policy mean (rl_games' ``bound_loss``): the batch mean
    of sum_a max(|mean_a| - bounds_loss_bound, 0)^2, added to the loss; 0 (the default) is off.
    Why it exists: the env clamps actions to [-1, 1], and past the clamp a mean only moves the
    share of clamped samples, so nothing holds it in range: the finger means of the 1680-s H100
    run sat beyond +-1 in 33-72 % of steps (issue 31). rl_games' configs use 1e-4; 0.01 pulls a
    mean 0.25 past the bound back as hard as the entropy bonus (0.005) pushes the log-std up.
    Why off: with 0.01, the scale-aware value clip and the critic's own rate together, RSE seed 1
    reached 4.7 % training success by iteration 188 against 9.1 % with all three off (H100,
    ``docs/research/2026-12-21-h100-do-the-new-learner-and-scope-defaults-learn-faster.md``)."""
    bounds_loss_bound: float = 1.0
    """|mean| beyond which the bounds loss acts (action units): the env's clamp. rl_games uses 1.1."""
    learning_rate: float = 1e-3
    """Adam learning rate of the actor (the start value under the adaptive schedule); also the
    critic's when ``critic_learning_rate`` is 0."""
    critic_learning_rate: float = 0.0
    """Fixed Adam learning rate of the critic, in its own parameter group with its own
    gradient-norm clip; the adaptive schedule moves the actor's rate only. 0 (the default): the
    critic shares the actor's group (one rate, driven by the policy's KL, and one gradient-norm
    clip over all parameters); off by default with the bounds loss (see ``bounds_loss_coef``:
    together they learned more slowly on the GPU). Why it exists: the KL rule held the shared rate near
    4e-5 in the 1680-s H100 run (issue 31), a rate set by the policy's KL that says nothing about
    the value fit, which ended at 0.88 explained variance; and under one clip the value loss's
    gradient (returns ~63) shrank the actor's step. 3e-4 is a common fixed Adam rate for PPO
    critics (Stable-Baselines3's default), not tuned here; on the 1-D toy task, whose shared rate
    climbs to 1e-2, it is too slow for the critic to catch up within 40 iterations."""
    schedule: Literal["adaptive", "fixed"] = "adaptive"
    """'adaptive': scale the rate by 1.5 to keep the policy KL near desired_kl; 'fixed': constant."""
    desired_kl: float = 0.01
    """Target KL(old || new) per mini-batch for the adaptive schedule."""
    min_learning_rate: float = 1e-5
    """Lower bound of the adaptive learning rate."""
    max_learning_rate: float = 1e-2
    """Upper bound of the adaptive learning rate."""
    max_grad_norm: float = 1.0
    """Global gradient-norm clip."""
    init_noise_std: float = 0.5
    """Initial action standard deviation (state-independent, learned as log-std). Actions live in
    [-1, 1], so rsl_rl's 1.0 spends most early samples at the clamp; at the KL-limited learning
    rate of the 1024-wide networks the std barely falls within a run (1.0 -> 0.95 in 365 H100
    iterations). On the CPU A/B (16 Inspire worlds, 4 sequences, two seeds) 0.5 ended with longer
    episodes than 1.0 both times: 19.0 vs 17.5 and 19.3 vs 17.4 steps
    (experiments/results/cpu-2026-12-12-noise-std/)."""
    max_noise_std: float = 0.0
    """Upper bound of the learned action std (action units), enforced by projecting the log-std
    parameter after every optimizer step (so the std can still fall from the bound); 0: no bound.
    An option against the std growth of issue 31 (0.50 -> 0.74), off by default: the bounds loss
    (``bounds_loss_coef``) and ``entropy_coef`` 0, also options, act on its causes, the bound
    only on the symptom."""
    learn_noise_std: bool = True
    """Learn the action std (rsl_rl's default). False holds it at ``init_noise_std`` for the
    whole run (a fixed exploration noise, as in DeepMimic-style motion imitation); the entropy
    bonus then has nothing to act on. Why it is an option: the adaptive rate keeps the policy KL
    near ``desired_kl``, and a Gaussian's KL for a mean step d is d^2 / (2 std^2), so a lower std
    alone slows the mean down (std 0.3, H200: training success 12.6 % at 420 s against 16.1 and
    25.2 % for two seeds at 0.5), while a larger ``desired_kl`` with a learned std lets the
    entropy bonus inflate the std (desired_kl 0.02: 0.50 -> 0.95 in 400 s). Holding the std
    lets a run trade noise for KL (experiments/results/h200-2026-12-13-less-noise/)."""
    init_noise_std_per_action: tuple[float, ...] = ()
    """Initial std of each action channel, one entry per action; empty: ``init_noise_std`` on
    every channel. For the Inspire the first 6 channels drive the wrist and the last 6 the
    fingers (`dexplore.sim.control`). Why it was added: a replay of a trained policy with the
    training noise added back to its clamped mean found the finger noise costly (43 % -> 28 %
    train success). That replay overstated the cost: PPO samples around the raw mean, and
    channels saturated beyond +-1 stay at their limit whatever the noise. Replayed as PPO samples,
    the training noise costs a few points (36.1 % -> 32.6 % for a 420-s policy;
    experiments/results/cpu-2026-12-13-noisy-eval/, its erratum)."""
    actor_hidden_dims: tuple[int, ...] = (1024, 1024, 1024, 512)
    """Hidden layer widths of the policy MLP."""
    critic_hidden_dims: tuple[int, ...] = (1024, 1024, 1024, 512)
    """Hidden layer widths of the value MLP."""
    activation: Literal["elu", "relu", "tanh"] = "elu"
    """Hidden activation of both MLPs."""
    normalize_observations: bool = True
    """Normalize observations with running mean/var (updated during rollouts only)."""
    use_clipped_value_loss: bool = True
    """Clip the value update around the rollout's value (PPO2 style) to the range that
    ``value_clip_scale`` sets; False: the plain mean squared error."""
    value_clip_scale: Literal["return_rms", "absolute"] = "absolute"
    """The value clip's half-width: "return_rms", clip_param times the root mean square of the
    rollout's returns (over all ranks), so the clip means the same at any return scale;
    "absolute" (the default), clip_param in return units; the default with the bounds loss and
    the critic's own rate (see ``bounds_loss_coef``: together they learned more slowly on the
    GPU). Why "return_rms" exists: the returns
    of the 1680-s H100 run are about 63, where an absolute clip of 0.2 lets a value move 0.3 %
    of its target per update (issue 31). On the 1-D toy task (returns up to ~100) a raw critic
    explains under 0.4 of the return variance after 40 iterations with the absolute clip and the
    actor's rate, 0.97 with this clip on the actor's rate (tests/test_ppo_learning.py)."""
    normalize_value: bool = False
    """Train the critic on normalized returns (rl_games' ``normalize_value``): a running
    mean/variance of the returns, updated once per iteration before the update; the critic
    predicts (V - mean) / std, and GAE uses its output mapped back to return units. Why: the
    returns here are survival sums (a step reward near 0.85 for up to 1 / (1 - gamma) steps),
    and in return units the value clip of +-clip_param lets a value move 0.2 per iteration
    toward targets of 40-85; in a 420-s H100 run the value loss grew from 2.6 to 50 while episodes
    lengthened (experiments/results/h100-2026-12-13-rse-vs-norse-smoothed/rse_seed1). Normalized, the clip and
    the shared KL-limited learning rate act on a unit-scale target. Off by default: on an H100
    (2026-12-13, seed 0) it trained worse, 8.3 % pooled train success against 34.7 and 43.1 % for
    two default seeds, and without it the critic already explains 0.89-0.99 of the return
    variance (``value_explained_variance``; experiments/results/h100-2026-12-13-critic-fixed-std)."""

    def validate(self) -> "PPOConfig":
        """Raise LearnConfigError naming the first broken rule; return self."""
        positive = ("num_steps_per_env", "num_learning_epochs", "num_mini_batches", "clip_param",
                    "learning_rate", "desired_kl", "min_learning_rate", "max_learning_rate",
                    "max_grad_norm", "init_noise_std")
        for name in positive:
            if not getattr(self, name) > 0:
                raise LearnConfigError(f"PPOConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if any(not float(x) > 0 for x in self.init_noise_std_per_action):
            raise LearnConfigError(f"PPOConfig.init_noise_std_per_action entries must be > 0, got "
                                   f"{tuple(self.init_noise_std_per_action)!r}")
        for name in ("gamma", "lam"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise LearnConfigError(f"PPOConfig.{name} must be in [0, 1], got {getattr(self, name)!r}")
        for name in ("value_loss_coef", "entropy_coef", "bounds_loss_coef", "critic_learning_rate", "max_noise_std"):
            if getattr(self, name) < 0:
                raise LearnConfigError(f"PPOConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if self.schedule not in ("adaptive", "fixed"):
            raise LearnConfigError(f"PPOConfig.schedule must be 'adaptive' or 'fixed', got {self.schedule!r}")
        initial = tuple(self.init_noise_std_per_action) or (self.init_noise_std,)
        if self.max_noise_std > 0 and max(initial) > self.max_noise_std:
            raise LearnConfigError(f"PPOConfig.max_noise_std={self.max_noise_std} is below the initial std "
                                   f"{initial if len(initial) > 1 else initial[0]}")
        if not self.bounds_loss_bound > 0:
            raise LearnConfigError(f"PPOConfig.bounds_loss_bound must be > 0, got {self.bounds_loss_bound!r}")
        if self.value_clip_scale not in ("return_rms", "absolute"):
            raise LearnConfigError(f"PPOConfig.value_clip_scale must be 'return_rms' or 'absolute', got "
                                   f"{self.value_clip_scale!r}")
        if self.activation not in ("elu", "relu", "tanh"):
            raise LearnConfigError(f"PPOConfig.activation must be elu|relu|tanh, got {self.activation!r}")
        if not self.min_learning_rate <= self.learning_rate <= self.max_learning_rate:
            raise LearnConfigError("PPOConfig needs min_learning_rate <= learning_rate <= max_learning_rate, got "
                                   f"{self.min_learning_rate} / {self.learning_rate} / {self.max_learning_rate}")
        for name in ("actor_hidden_dims", "critic_hidden_dims"):
            dims = getattr(self, name)
            if len(dims) == 0 or any(int(d) <= 0 for d in dims):
                raise LearnConfigError(f"PPOConfig.{name} must be a non-empty tuple of positive ints, got {dims!r}")
        return self


@dataclass(frozen=True)
class RunnerConfig:
    """The training loop around PPO: seeding, checkpoints, logging."""

    seed: int = 0
    """Base seed; rank r of a distributed run seeds its RNGs with seed + r."""
    max_iterations: int = 1500
    """Total iterations learn() trains to when it gets no num_iterations."""
    save_interval: int = 50
    """Write a checkpoint every this many iterations (and always at the end of learn())."""
    keep_checkpoints: int = 3
    """Keep the newest this many model_<iteration>.pt files (0: keep all)."""
    progress_bar: bool = True
    """Show a tqdm bar (rank 0 only)."""
    tensorboard: bool = True
    """Write TensorBoard events next to metrics.jsonl (rank 0 only)."""
    tf32: bool = True
    """On CUDA, let fp32 matmuls use TF32 tensor cores (a process-wide torch setting): the
    PPO update of the 1024-wide MLPs runs several times faster, at ~1e-3 relative precision."""
    reset_env_on_resume: bool = False
    """False: resume continues from the observation stored in the checkpoint, exact when the
    env's load_state_dict restores its full state. True: call env.reset() after loading."""

    def validate(self) -> "RunnerConfig":
        """Raise LearnConfigError naming the first broken rule; return self."""
        if self.max_iterations < 0:
            raise LearnConfigError(f"RunnerConfig.max_iterations must be >= 0, got {self.max_iterations}")
        if self.save_interval <= 0:
            raise LearnConfigError(f"RunnerConfig.save_interval must be > 0, got {self.save_interval}")
        if self.keep_checkpoints < 0:
            raise LearnConfigError(f"RunnerConfig.keep_checkpoints must be >= 0, got {self.keep_checkpoints}")
        return self


def config_to_dict(cfg) -> dict:
    """A dataclass config as a plain dict of primitives (tuples become lists), safe for
    JSON and for torch.load(weights_only=True)."""
    def plain(v):
        if isinstance(v, (tuple, list)):
            return [plain(x) for x in v]
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        return v
    return {k: plain(v) for k, v in dataclasses.asdict(cfg).items()}


def config_from_dict(cls, data: dict):
    """Inverse of config_to_dict for PPOConfig / RunnerConfig (lists become tuples)."""
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise LearnConfigError(f"{cls.__name__}: unknown keys {sorted(unknown)}")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}).validate()
