"""The README figures, taken from the viewer in headless Chromium: ``docs/viewer.png`` (the
Inspire hand grasping a bundled box sequence, :func:`dexplore.viewer.figure.grasp_rollouts`)
and, with ``--student RUN``, a dexplore-distill run's rollout with its camera frustum and the
point cloud it acts on.

    python -m dexplore.cli.figure docs/viewer.png
    python -m dexplore.cli.figure docs/viewer_student.png --student RUN
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import CliParser, run_cli

__all__ = ["main"]

PROG = "python -m dexplore.cli.figure"


def main(argv=None) -> int:
    """Write the figure ``argv`` asks for; exit status 0, or 2 with one line ``PROG: error: ...``
    for a user error (a bad option, an unknown sequence, a run or corpus that cannot be read)."""
    return run_cli(PROG, lambda: _main(argv))


def _main(argv) -> int:
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from dexplore.assets import load_hand
    from dexplore.data.corpus import Corpus, load_corpus
    from dexplore.env.config import EnvConfig
    from dexplore.sim.config import SimConfig
    from dexplore.viewer.env_recorder import make_eval_env
    from dexplore.viewer.figure import grasp_rollouts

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
    t = r.frame_count - 1
    _screenshot(r, t, a, lambda v: v.aim_at(r, t, distance=a.distance))
    print(f"figure: {a.out} ({a.out.stat().st_size // 1024} kB), {int(r.contacts[-1].sum())} contact bodies")
    return 0


def _student_figure(a) -> int:
    """The student's rollout of ``a.sequence`` at its last frame, seen from beside the line from
    its camera to the object, so the frustum, the cloud and the hand are all in view."""
    from dexplore.viewer.student import student_source

    (r,) = student_source(a.student, worlds=1, frames=a.steps, device="cpu", sequences=(a.sequence,),
                          seed=a.seed)()
    t = r.frame_count - 1
    cam, obj = r.camera_pose[t, :3].astype(np.float64), r.object_pose[t, :3].astype(np.float64)
    mid = obj + 0.45 * (cam - obj)
    side = np.cross(cam - obj, [0.0, 0.0, 1.0])
    side = side / max(np.linalg.norm(side), 1e-9)
    eye = mid + a.distance * side + np.array([0.0, 0.0, 0.3 * a.distance])
    _screenshot(r, t, a, lambda v: v.aim(mid, position=eye))
    seen = np.bincount(r.point_label[t], minlength=3)
    print(f"figure: {a.out} ({a.out.stat().st_size // 1024} kB), {seen[1]} object and {seen[2]} hand points")
    return 0


def _screenshot(rollout, t: int, a, aim) -> None:
    """Serve ``rollout`` paused at frame ``t``, point the camera with ``aim(viewer)``, and write
    the headless-Chromium screenshot of the page to ``a.out`` (viewer on port ``a.port``)."""
    from dexplore.viewer.app import RolloutViewer
    from dexplore.viewer.browser import screenshot

    v = RolloutViewer(port=a.port)
    try:
        v.add_rollouts([rollout])
        v.gui_playing.value = False
        v._seek(t)
        aim(v)
        screenshot(v.url, a.out, budget_ms=16000, timeout_s=240.0)
    finally:
        v.close()


if __name__ == "__main__":
    raise SystemExit(main())
