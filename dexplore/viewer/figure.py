"""The README figure (``docs/viewer.png``): the Inspire hand grasping a bundled box sequence,
taken from the env-aware path in headless Chromium.

    python -m dexplore.viewer.figure docs/viewer.png
    python -m dexplore.viewer.figure docs/viewer_student.png --student RUN   # a dexplore-distill run:
                                  # its rollout with its camera frustum and point cloud

:func:`grasp_rollouts`: each world of a ``DexploreEnv`` starts at its sequence's grasp onset
frame (:func:`dexplore.viewer.env_recorder.closure_fraction` of the fingertip
surface distances: the first frame at 70 % of its largest) with the palm at the reference palm pose, then the env steps while the
finger channels close by ``squeeze`` (wrist residual 0: the palm holds). Every frame is
recorded by :class:`EnvRecorder` (robot, reference ghost at the env's (sequence, frame),
scope envelopes, reward terms, contacts from the simulation).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dexplore.viewer.env_recorder import EnvRecorder, closure_fraction

__all__ = ["grasp_rollouts", "main"]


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


PROG = "python -m dexplore.viewer.figure"


def main(argv=None) -> int:
    """Write the figure ``argv`` asks for; exit status 0, or 2 with one line ``PROG: error: ...``
    for a user error (a bad option, an unknown sequence, a run or corpus that cannot be read)."""
    from dexplore.cli.errors import run_cli

    return run_cli(PROG, lambda: _main(argv))


def _main(argv) -> int:
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from dexplore.assets import load_hand
    from dexplore.cli.errors import CliParser
    from dexplore.data.corpus import Corpus, load_corpus
    from dexplore.env.config import EnvConfig
    from dexplore.sim.config import SimConfig
    from dexplore.viewer.app import RolloutViewer
    from dexplore.viewer.browser import screenshot
    from dexplore.viewer.env_recorder import make_eval_env

    p = CliParser(prog=PROG, description=(__doc__ or "").splitlines()[0])
    p.add_argument("out", type=Path, nargs="?", default=Path("docs/viewer.png"))
    p.add_argument("--sequence", default="box_000")
    p.add_argument("--port", type=int, default=8097, help="viewer port (0: any free port)")
    p.add_argument("--distance", type=float, default=0.28, help="camera distance [m]")
    p.add_argument("--steps", type=int, default=8)
    p.add_argument("--student", type=Path, default=None,
                   help="a dexplore-distill run: its rollout of --sequence, --steps frames, with its camera")
    p.add_argument("--seed", type=int, default=0, help="--student: seed of its camera and eps")
    a = p.parse_args(argv)
    if a.steps < 1 or a.distance <= 0 or not 0 <= a.port <= 65535:
        p.error(f"--steps must be >= 1, --distance > 0 and --port in 0..65535, got {a.steps}, {a.distance} "
                f"and {a.port}")
    if not a.out.parent.is_dir():
        p.error(f"{a.out}: its folder {a.out.parent} does not exist")
    if a.student is not None:
        return _student_figure(a)
    corpus = load_corpus()
    if a.sequence not in corpus.names:
        p.error(f"--sequence {a.sequence}: no such sequence in the bundled corpus ({corpus.names[0]}, ...)")
    cfg = EnvConfig(hand="inspire", world_count=1, device="cpu", action_smoothing=1.0)  # scripted actions
    env = make_eval_env(load_hand("inspire"), Corpus((corpus.get(a.sequence),)), cfg,
                        SimConfig(world_count=1), "cpu")
    (r,) = grasp_rollouts(env, steps=a.steps, envelopes=cfg.kappa_min)
    v = RolloutViewer(port=a.port)
    try:
        v.add_rollouts([r])
        v.gui_playing.value = False
        v._seek(r.frame_count - 1)
        v.aim_at(r, r.frame_count - 1, distance=a.distance)
        screenshot(v.url, a.out, budget_ms=16000, timeout_s=240.0)
    finally:
        v.close()
    print(f"figure: {a.out} ({a.out.stat().st_size // 1024} kB), {int(r.contacts[-1].sum())} contact bodies")
    return 0


def _student_figure(a) -> int:
    """The student's rollout of ``a.sequence`` at its last frame, seen from beside the line from
    its camera to the object, so the frustum, the cloud and the hand are all in view."""
    from dexplore.viewer.student import student_source
    from dexplore.viewer.app import RolloutViewer
    from dexplore.viewer.browser import screenshot

    (r,) = student_source(a.student, worlds=1, frames=a.steps, device="cpu", sequences=(a.sequence,),
                          seed=a.seed)()
    t = r.frame_count - 1
    cam, obj = r.camera_pose[t, :3].astype(np.float64), r.object_pose[t, :3].astype(np.float64)
    mid = obj + 0.45 * (cam - obj)
    side = np.cross(cam - obj, [0.0, 0.0, 1.0])
    side = side / max(np.linalg.norm(side), 1e-9)
    v = RolloutViewer(port=a.port)
    try:
        v.add_rollouts([r])
        v.gui_playing.value = False
        v._seek(t)
        v.aim(mid, position=mid + a.distance * side + np.array([0.0, 0.0, 0.3 * a.distance]))
        screenshot(v.url, a.out, budget_ms=16000, timeout_s=240.0)
    finally:
        v.close()
    seen = np.bincount(r.point_label[t], minlength=3)
    print(f"figure: {a.out} ({a.out.stat().st_size // 1024} kB), {seen[1]} object and {seen[2]} hand points")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
