"""Warp kernels of the sim-to-real randomization options of the task (`EnvConfig.obs_noise`,
`EnvConfig.action_latency`): Gaussian observation noise per column and a per-world delay of the
applied action. Per world, graph-capturable (the noise counter lives on the device) and
allocation-free."""

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def add_obs_noise(std: wp.array(dtype=float), counter: wp.array(dtype=wp.int32), seed: int,
                  # outputs
                  obs: wp.array(dtype=float, ndim=2)):
    """One thread = (world, column): ``obs[w, c] += std[c] * n`` with n ~ N(0, 1) drawn from
    (seed, counter[0], w, c); columns of std 0 are left as they are."""
    w, c = wp.tid()
    s = std[c]
    if s > 0.0:
        state = wp.rand_init(seed + counter[0] * 7919, w * obs.shape[1] + c)
        obs[w, c] = obs[w, c] + s * wp.randn(state)


@wp.kernel
def advance_counter(counter: wp.array(dtype=wp.int32)):
    """One thread: the next noise draw differs (also when a captured graph replays)."""
    counter[0] = counter[0] + 1


@wp.kernel
def delay_actions(applied: wp.array(dtype=float, ndim=2), latency: wp.array(dtype=wp.int32),
                  # outputs
                  history: wp.array(dtype=float, ndim=3), delayed: wp.array(dtype=float, ndim=2)):
    """One thread = (world, channel): push this step's applied action into the world's history
    (N, L + 1, C), newest first, and hand the world the one ``latency[w]`` steps old."""
    w, a = wp.tid()
    for k in range(history.shape[1] - 1, 0, -1):
        history[w, k, a] = history[w, k - 1, a]
    history[w, 0, a] = applied[w, a]
    delayed[w, a] = history[w, latency[w], a]


@wp.kernel
def fill_history(mask: wp.array(dtype=wp.int32), action: wp.array(dtype=float, ndim=2),
                 # outputs
                 history: wp.array(dtype=float, ndim=3)):
    """One thread = (world, channel): a reset world's history holds its start action only (the
    commands in flight before the episode are the one that holds its start pose)."""
    w, a = wp.tid()
    if mask[w] == 0:
        return
    for k in range(history.shape[1]):
        history[w, k, a] = action[w, a]
