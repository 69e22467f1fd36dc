"""Rollouts of chosen worlds of a :class:`dexplore.env.DexploreEnv`: the robot as simulated,
the reference ghost at each world's current (sequence, frame), the RSE scope envelopes at
that (sequence, frame) and the reward terms.

Used by ``dexplore-view RUN_DIR|CKPT`` (:func:`play_policy`: the deterministic policy from
frame 0 of chosen sequences), by ``dexplore-view --corpus`` (:func:`corpus_rollouts`: the
robot hand placed at the reference palm pose) and by ``dexplore-train --viewer``
(:class:`dexplore.viewer.live.LiveViewer` records through :class:`EnvRecorder`).

Cost of one :meth:`EnvRecorder.capture` (K recorded worlds): on the device a gather of the
K rows of ``seq``, ``frame``, ``reward_terms`` and of the K envelope rows (S, F, 5)[seq,
frame], then one small device-to-host copy each; plus :meth:`RolloutRecorder.capture`'s K
body/joint/object copies. The reference ghost is read from the bank's host copies (NumPy).
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from dexplore.viewer.errors import RolloutError
from dexplore.viewer.recorder import RolloutRecorder
from dexplore.viewer.rollout import Rollout

__all__ = ["EnvRecorder", "corpus_rollouts", "play_policy", "pick_references", "play_student",
           "spread_worlds"]


def spread_worlds(num_envs: int, count: int) -> list[int]:
    """``count`` world indices spread evenly over ``range(num_envs)`` (the env places worlds
    of one object side by side, so the first few would all show the same object)."""
    count = max(1, min(int(count), int(num_envs)))
    return sorted({int(round(x)) for x in np.linspace(0, num_envs - 1, count)})


class EnvRecorder:
    """Collects frames of ``world_ids`` of ``env`` (a ``DexploreEnv``).

    Args:
        env: the env; its ``world``, ``seq``/``frame`` (N,) int32, ``bank`` (host
            ``keypoints`` (S, F, 21, 3), ``obj_pose`` (S, F, 7), ``names``),
            ``scopes.envelope`` (S, F, 5) and ``reward_terms`` (N, R) are read.
        world_ids: worlds to record (a few).
        rewards, scopes: record the reward terms / scope envelopes (off for a kinematic
            corpus replay, where neither means anything). Scopes are named by the env's
            ``SCOPE_CRITERIA`` (envelope columns); the scene's ``envelope_anchor`` draws
            ``keypoints`` [m] around the reference fingertips and ``object_position`` [m] around
            the reference object; rotation [rad], surface-vector and contact (mismatched pairs)
            envelopes are shown as text only.
        camera: optional ``dexplore.sim.camera.WorldCamera`` of ``env``'s world (a student's):
            each frame also records its ``points_world``, ``point_label`` and ``cam_pose`` rows
            as they are at :meth:`capture` time (call it after the camera's capture).
    """

    def __init__(self, env, world_ids: Sequence[int], rewards: bool = True, scopes: bool = True,
                 camera=None):
        import torch
        import warp as wp
        import dexplore_kernels as dk
        from dexplore.env.scopes import SCOPE_CRITERIA

        self.env = env
        self.world_ids = [int(w) for w in world_ids]
        self.recorder = RolloutRecorder(env.world, self.world_ids, hand_name=getattr(env.hand, "name", ""),
                                        fps=1.0 / env.control_dt)
        self.reward_names = tuple(dk.REWARD_TERMS) if rewards else ()
        self.scope_names = tuple(SCOPE_CRITERIA) if scopes else ()
        dev = env.world.cfg.device
        self._ids = torch.as_tensor(self.world_ids, dtype=torch.long, device=wp.device_to_torch(dev))
        self._seq, self._frame = wp.to_torch(env.seq), wp.to_torch(env.frame)
        self._terms = wp.to_torch(env.reward_terms) if rewards else None
        self._envelope = wp.to_torch(env.scopes.envelope) if scopes else None
        self.camera = camera
        if camera is not None:
            fx, fy, cx, cy = camera.intrinsics
            self._fov = (float(2.0 * np.arctan(cy / fy)), float(cx / cy))
        self.clear()

    def clear(self) -> None:
        self.frames: list[dict[str, np.ndarray]] = []

    def capture(self) -> dict[str, np.ndarray]:
        """Host copies of this step's read-outs of the recorded worlds (leading axis
        ``world_ids``), plus ``seq`` (K,) int: the reference sequence of each."""
        seq_t, frame_t = self._seq[self._ids].long(), self._frame[self._ids].long()
        seq, frame = seq_t.cpu().numpy(), frame_t.cpu().numpy()
        out = self.recorder.capture()
        bank = self.env.bank
        out["ref_keypoints"] = np.array(bank.keypoints[seq, frame], np.float32)
        out["ref_object_pose"] = np.array(bank.obj_pose[seq, frame], np.float32)
        if self._terms is not None:
            out["reward_terms"] = self._terms[self._ids].cpu().numpy()
        if self._envelope is not None:
            out["scope_envelopes"] = self._envelope[seq_t, frame_t].cpu().numpy()
        if self.camera is not None:
            views = self.camera.torch_views()
            out["points"] = views["points_world"][self._ids].cpu().numpy()
            out["point_label"] = views["point_label"][self._ids].cpu().numpy().astype(np.int8)
            out["camera_pose"] = views["cam_pose"][self._ids].cpu().numpy()
        out["seq"] = seq
        return out

    def record(self) -> None:
        """Append one frame (:meth:`capture`)."""
        self.frames.append(self.capture())

    def rollouts(self, frames: list[dict[str, np.ndarray]] | None = None) -> list[Rollout]:
        """One validated :class:`Rollout` per recorded world from ``frames`` (default: those
        recorded). A world whose sequence changed (a reset in training) is named after its
        latest sequence with the count of earlier ones."""
        frames = self.frames if frames is None else frames
        if not frames:
            return []
        names = self.env.bank.names
        seqs = np.stack([f["seq"] for f in frames], axis=1)           # (K, T)
        labels = []
        for row in seqs:
            earlier = len(set(row.tolist())) - 1
            labels.append(names[int(row[-1])] + (f" (+{earlier} earlier)" if earlier else ""))
        self.recorder.sequence_names = labels
        cam_keys = ("points", "point_label", "camera_pose")
        body = [{k: v for k, v in f.items() if k != "seq" and k not in cam_keys} for f in frames]
        out = self.recorder.rollouts(reward_names=self.reward_names, scope_names=self.scope_names, frames=body)
        if self.camera is None:
            return out
        cam = {k: np.stack([f[k] for f in frames], axis=1) for k in cam_keys}   # (K, T, ...)
        return [dataclasses.replace(r, camera_fov=self._fov, **{k: v[i] for k, v in cam.items()})
                .validate(f"world {r.world_index}") for i, r in enumerate(out)]


def _head(r: Rollout, count: int) -> Rollout:
    """The first ``count`` frames of ``r``."""
    cut = {k: getattr(r, k)[:count] for k in ("body_pose", "joint_q", "object_pose", "ref_keypoints",
                                              "ref_object_pose", "contacts", "reward_terms", "scope_envelopes",
                                              "points", "point_label", "camera_pose") if getattr(r, k) is not None}
    return dataclasses.replace(r, **cut)


def pick_references(corpus, count: int, names: Sequence[str] = ()):
    """A corpus of the references of ``corpus`` named ``names`` (all must exist; otherwise
    RolloutError naming the missing ones), else of its first ``count``."""
    from dexplore.data.corpus import Corpus

    refs = list(corpus.references)
    if names:
        by_name = {r.name: r for r in refs}
        if missing := [n for n in names if n not in by_name]:
            raise RolloutError(f"no sequence {missing} in the corpus (has {sorted(by_name)[:8]}...)")
        refs = [by_name[n] for n in names]
    else:
        refs = refs[:max(1, count)]
    return Corpus(tuple(refs))


def make_eval_env(hand, corpus, env_cfg, sim_cfg, device: str = "cpu"):
    """A ``DexploreEnv`` with one world per reference of ``corpus`` (world i plays sequence
    i), built as ``dexplore.eval.rollout.evaluate`` builds it (no randomization)."""
    from dexplore.env import DexploreEnv

    n = len(corpus.references)
    env_cfg = dataclasses.replace(env_cfg, world_count=n, device=device)
    sim_cfg = dataclasses.replace(sim_cfg, randomize=False)
    return DexploreEnv(hand, corpus, env_cfg, sim_cfg, world_sequences=np.arange(n))


def play_policy(env, policy, frames: int | None = None) -> list[Rollout]:
    """Deterministic rollouts of ``policy`` (raw obs (N, num_obs) -> actions (N, A)) in every
    world of ``env`` from frame 0 of world i's sequence i (modulo the sequence count;
    ``env.reset_for_evaluation``).

    Each rollout has the start state plus one frame per control step, cut to its sequence's
    length (at most ``frames`` + 1 frames). Returns one rollout per world.
    """
    import torch

    n = env.num_envs
    seqs = np.arange(n) % len(env.bank.names)
    lengths = env.bank.lengths[seqs]
    steps = int(lengths.max()) - 1 if frames is None else min(int(frames), int(lengths.max()) - 1)
    obs = env.reset_for_evaluation(seqs)
    rec = EnvRecorder(env, range(n))
    rec.record()
    with torch.no_grad():
        for _ in range(steps):
            obs = env.step(policy(obs))[0]
            rec.record()
    return [_head(r, min(int(lengths[i]), steps + 1)) for i, r in enumerate(rec.rollouts())]


def play_student(env, actor, frames: int | None = None) -> list[Rollout]:
    """Rollouts of a vision student (``actor``: a ``dexplore.learn.student_actor.StudentActor``;
    its eps drawn once per world at bind, kept for the episode) in every world of ``env`` from
    frame 0 of world i's sequence i, as :func:`play_policy`. Each frame also holds the
    student's camera pose and its point cloud of that frame (world frame, labelled), the cloud
    the student acts on at that frame. Returns one rollout per world."""
    import torch

    n = env.num_envs
    seqs = np.arange(n) % len(env.bank.names)
    lengths = env.bank.lengths[seqs]
    steps = int(lengths.max()) - 1 if frames is None else min(int(frames), int(lengths.max()) - 1)
    obs = env.reset_for_evaluation(seqs)
    actor.bind(env)
    rec = EnvRecorder(env, range(n), camera=actor.sobs.camera)
    with torch.no_grad():
        for k in range(steps + 1):
            action = actor(obs)          # refreshes the camera and cloud to this frame's state first
            rec.record()
            if k < steps:
                obs = env.step(action)[0]
    return [_head(r, min(int(lengths[i]), steps + 1)) for i, r in enumerate(rec.rollouts())]


def closure_fraction(surf_dist: np.ndarray, open_dist: float = 0.06, closed_dist: float = 0.01) -> np.ndarray:
    """Finger closure in [0, 1] from the reference fingertips' distances to the object
    surface (..., 5) [m]: 0 at ``open_dist`` or farther, 1 at ``closed_dist`` or nearer
    (mean over the five fingertips)."""
    c = (open_dist - np.asarray(surf_dist, np.float64)) / (open_dist - closed_dist)
    return np.clip(c, 0.0, 1.0).mean(axis=-1)


def corpus_rollouts(env, max_closure: float = 0.6) -> list[Rollout]:
    """The robot hand of ``env`` (world i on sequence i modulo S, e.g. :func:`make_eval_env`)
    placed kinematically at the reference palm pose ``env.bank.root_pose[s, f]`` in every
    frame f, the object at the reference pose, and the fingers closed by
    :func:`closure_fraction` of the reference fingertip-surface distances: finger joint
    ``q = q0 + c * max_closure * (upper - q0)`` (q0: the open pose, 0 clipped to the limits).
    No physics steps (contacts stay off). One rollout per world, its sequence's length."""
    w, bank, n = env.world, env.bank, env.num_envs
    seqs = np.arange(n) % len(bank.names)
    lengths = bank.lengths[seqs]
    lo = np.asarray(w.layout.finger_lower, np.float64)
    hi = np.asarray(w.layout.finger_upper, np.float64)
    q0 = np.clip(0.0, lo, hi)
    mask = np.ones(n, np.int32)
    rec = EnvRecorder(env, range(n), rewards=False, scopes=False)
    tips = [4, 8, 12, 16, 20]
    env.seq.assign(seqs.astype(np.int32))     # the env's own reset may have drawn others
    for f in range(int(lengths.max())):
        fr = np.minimum(f, lengths - 1)
        c = closure_fraction(bank.surf_dist[seqs, fr][:, tips])
        fq = q0[None] + (c * max_closure)[:, None] * (hi - q0)[None]
        w.reset(mask, bank.root_pose[seqs, fr], fq.astype(np.float32), bank.obj_pose[seqs, fr])
        env.frame.assign(fr.astype(np.int32))
        rec.record()
    return [_head(r, int(lengths[i])) for i, r in enumerate(rec.rollouts())]
