"""``dexplore-info``: summary tables of the bundled (or a given) corpus, the object
library and the robot hands."""

from __future__ import annotations

import json

from .errors import CliParser

__all__ = ["main", "markdown_table"]


def markdown_table(rows: list[dict], keys: list[str]) -> str:
    def fmt(v):
        if isinstance(v, float):
            return f"{v:.3g}"
        if isinstance(v, (list, tuple)):
            return " ".join(fmt(x) for x in v)
        return str(v)

    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(fmt(r.get(k, "")) for k in keys) + " |" for r in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from .errors import run_cli

    return run_cli("dexplore-info", lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    p = CliParser(prog="dexplore-info", description=" ".join((__doc__ or "").split("\n\n")[0].split()))
    p.add_argument("--corpus", default=None, help="corpus folder (default: the bundled one)")
    p.add_argument("--hands", nargs="*", default=None, help="hands (default: the built-in ones)")
    p.add_argument("--sequences", action="store_true", help="also list every sequence")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.add_argument("--smooth", type=float, default=0.0, metavar="SIGMA",
                   help="Gaussian smoothing sigma [s] applied before the quality figures (real MoCap: 0.03-0.05; "
                        "default 0: none)")
    a = p.parse_args(argv)

    import numpy as np

    from dexplore.assets import hand_names, hand_summary, load_hand
    from dexplore.data.corpus import corpus_summary, load_corpus

    hands = [hand_summary(load_hand(h)) for h in (a.hands or hand_names())]  # first: a bad spec fails fast
    corpus = load_corpus(a.corpus)
    if not (a.smooth >= 0):
        p.error(f"--smooth must be >= 0 [s], got {a.smooth}")
    rows = corpus_summary(corpus, smoothing=a.smooth)
    objs = sorted({r["object"] for r in rows})
    per_split = {s: [r for r in rows if r["split"] == s] for s in ("train", "test")}
    overview = []
    for split, rs in list(per_split.items()) + [("all", rows)]:
        if not rs:
            continue
        overview.append({
            "split": split, "sequences": len(rs), "frames": int(sum(r["frames"] for r in rs)),
            "seconds": float(sum(r["duration"] for r in rs)), "objects": len({r["object"] for r in rs}),
            "max_penetration_mm": 1000 * max(r["max_penetration"] for r in rs),
            "mean_jitter": float(np.mean([r["jitter"] for r in rs])),
            "contact_fraction": float(np.mean([r["contact_fraction"] for r in rs])),
            "no_contact_motion": float(np.mean([r["no_contact_motion"] for r in rs])),
            "passing_quality": f"{sum(bool(r['passes']) for r in rs)}/{len(rs)}",
        })
    if a.json:
        print(json.dumps({"corpus": overview, "sequences": rows, "hands": hands}, indent=1, default=str))
        return 0
    print(f"Corpus: {corpus.info.get('generator', a.corpus or 'bundled')} "
          f"(seed {corpus.info.get('seed', '-')}), {len(objs)} objects: {', '.join(objs)}\n")
    print(markdown_table(overview, list(overview[0])))
    if a.sequences:
        print()
        print(markdown_table(rows, ["sequence", "split", "object", "frames", "duration", "max_penetration",
                                    "jitter", "contact_fraction", "no_contact_motion", "passes"]))
    print("\nHands:\n")
    print(markdown_table(hands, ["name", "dofs", "finger_dofs", "actuated", "mimic", "actions", "keypoints",
                                 "keypoint_mano_indices", "fingertips", "contact_bodies", "mass_kg"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
