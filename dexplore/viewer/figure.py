"""The rollouts of the README figure (``docs/viewer.png``, written by ``python -m
dexplore.cli.figure``): the Inspire hand grasping a bundled box sequence, on the env-aware path.

:func:`grasp_rollouts`: each world of a ``DexploreEnv`` starts at its sequence's grasp onset
frame (:func:`dexplore.viewer.env_recorder.closure_fraction` of the fingertip
surface distances: the first frame at 70 % of its largest) with the palm at the reference palm pose, then the env steps while the
finger channels close by ``squeeze`` (wrist residual 0: the palm holds). Every frame is
recorded by :class:`EnvRecorder` (robot, reference ghost at the env's (sequence, frame),
scope envelopes, reward terms, contacts from the simulation).
"""

from __future__ import annotations

import numpy as np

from dexplore.viewer.env_recorder import EnvRecorder, closure_fraction

__all__ = ["grasp_rollouts"]


def grasp_rollouts(env, steps: int = 8, squeeze: float = 0.8, envelopes=None):
    """One rollout per world of ``env`` (world i on sequence i modulo S), ``steps`` + 1 frames.

    Args:
        squeeze: added to every finger action channel (actions in [-1, 1]; -1 open).
        envelopes: optional 5 envelope values (``dexplore.env.scopes.SCOPE_CRITERIA`` order)
            written into every (sequence, frame) of ``env.scopes.envelope`` first, e.g. ``EnvConfig.kappa_min``
            (the scale RSE shrinks towards) for a figure of a trained run.
    """
    import torch
    import warp as wp

    n, bank, w = env.num_envs, env.bank, env.world
    seqs = np.arange(n) % len(bank.names)
    if envelopes is not None:
        wp.to_torch(env.scopes.envelope)[:] = torch.as_tensor(np.asarray(envelopes, np.float32))
    # the first frame of the grasp (fingers at 70 % of the sequence's closure): the reference
    # object is still at rest then, so the simulated hand closes on it where the ghost does
    closure = [closure_fraction(bank.surf_dist[s, :bank.lengths[s]][:, [4, 8, 12, 16, 20]]) for s in seqs]
    start = np.array([int(np.argmax(c >= 0.7 * c.max())) for c in closure])
    start = np.minimum(start, bank.lengths[seqs] - 1 - steps).clip(0)
    env.auto_reset = False
    env.enabled.zero_()
    env.seq.assign(seqs.astype(np.int32))
    env.frame.assign(start.astype(np.int32))
    q0 = np.clip(0.0, w.layout.finger_lower, w.layout.finger_upper).astype(np.float32)
    w.reset(np.ones(n, np.int32), bank.root_pose[seqs, start], np.repeat(q0[None], n, 0), bank.obj_pose[seqs, start])
    rec = EnvRecorder(env, range(n))
    rec.record()
    actions = wp.to_torch(w.actions).clone()
    with torch.no_grad():
        for k in range(steps):
            a = actions.clone()
            a[:, 6:] = (a[:, 6:] + squeeze * min(1.0, (k + 1) / (0.5 * steps))).clamp(-1.0, 1.0)
            env.step(a)
            rec.record()
    return rec.rollouts()
