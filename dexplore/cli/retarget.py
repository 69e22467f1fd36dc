"""``dexplore-retarget``: retarget human references onto a robot hand (AnyTeleop offline position
retargeting with dex-retargeting), writing robot references (``dexplore/data/ROBOT_FORMAT.md``).

    dexplore-retarget --hand inspire --out retargeted/inspire            # the bundled corpus
    dexplore-retarget --hand allegro --corpus my_corpus --out ret/allegro --split train
    dexplore-retarget --hand my_hand/spec.toml --references a.npz b.npz --out ret/mine

Writes ``<out>/<sequence>.npz`` per sequence and ``<out>/quality.json`` (per sequence and overall:
fingertip error against the human's [m] and object penetration [m]); prints one line per sequence.
"""

from __future__ import annotations

import json
from pathlib import Path

from .errors import CliParser

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    from .errors import run_cli

    return run_cli("dexplore-retarget", lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    import numpy as np

    from dexplore.assets import load_hand
    from dexplore.baselines.retarget import Retargeter, RetargetSettings
    from dexplore.data.corpus import SPLITS, load_run_corpus
    from dexplore.data.processing import trim
    from dexplore.data.reference import ReferenceError
    from dexplore.data.robot_reference import clear_reference_folder, save_robot_reference

    p = CliParser(prog="dexplore-retarget", description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("--hand", default="inspire", help="bundled hand name or a hand spec file")
    p.add_argument("--corpus", default=None, help="corpus folder (default: the bundled corpus)")
    p.add_argument("--references", nargs="+", default=[], help="reference files instead of a corpus")
    p.add_argument("--split", choices=SPLITS, default="all")
    p.add_argument("--out", type=Path, required=True, help="output folder of robot references")
    p.add_argument("--max-sequences", type=int, default=0, help="first N sequences (0: all)")
    p.add_argument("--max-frames", type=int, default=0, help="first N frames of each sequence at --fps (0: all)")
    p.add_argument("--fps", type=float, default=RetargetSettings.fps, help="rate to resample to [Hz]")
    p.add_argument("--normal-delta", type=float, default=RetargetSettings.normal_delta)
    p.add_argument("--huber-delta", type=float, default=RetargetSettings.huber_delta)
    p.add_argument("--overwrite", action="store_true",
                   help="replace the robot references (*.npz) and quality.json already in --out")
    a = p.parse_args(argv)
    if a.fps <= 0 or a.max_frames < 0 or a.max_sequences < 0:
        p.error("--fps must be > 0, --max-frames and --max-sequences >= 0")
    if a.normal_delta < 0 or a.huber_delta <= 0:  # a negative weight rewards jumping; SmoothL1 needs beta > 0
        p.error(f"--normal-delta must be >= 0 and --huber-delta > 0 [m], got {a.normal_delta} and {a.huber_delta}")
    spec = load_hand(a.hand)
    settings = RetargetSettings(normal_delta=a.normal_delta, huber_delta=a.huber_delta, fps=a.fps)
    retargeter = Retargeter(spec, a.hand, settings)  # a hand that cannot be retargeted fails here
    corpus = load_run_corpus(a.corpus, a.references)
    try:  # before --out is touched
        corpus = corpus.subset(a.split, a.max_sequences)
    except ReferenceError:
        raise ReferenceError(f"{a.corpus or 'the bundled corpus'}: no {a.split!r} sequences to retarget") from None
    refs, splits = corpus.references, dict(zip(corpus.names, corpus.splits))
    clear_reference_folder(a.out, replace=a.overwrite, remedy="pass --overwrite to replace them, or another --out")
    rows = {}
    for ref in refs:
        if a.max_frames:
            from dexplore.data.processing import resample

            ref = trim(resample(ref, a.fps) if abs(ref.fps - a.fps) > 1e-6 else ref, 0, a.max_frames)
        robot = retargeter.retarget(ref)
        robot = robot.replace(meta={**robot.meta, "split": splits[ref.name]})
        save_robot_reference(robot, a.out / f"{ref.name}.npz")
        rows[ref.name] = robot.quality()
        q = rows[ref.name]
        print(f"{ref.name}: {robot.num_frames} frames, fingertip error mean {100 * q['fingertip_error_mean_m']:.2f} cm "
              f"(max {100 * q['fingertip_error_max_m']:.2f}), penetration max {1000 * q['penetration_max_m']:.1f} mm")
    overall = {k: float(np.mean([r[k] for r in rows.values()])) for k in next(iter(rows.values()))} if rows else {}
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "quality.json").write_text(json.dumps({"hand": a.hand, "settings": retargeter.config_dict,
                                                    "overall_mean": overall, "sequences": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
