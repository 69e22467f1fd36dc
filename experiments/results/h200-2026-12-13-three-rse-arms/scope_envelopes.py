"""What RSE's adaptive envelopes were at the end of each run, by object group and phase.

    python scope_envelopes.py SCOPES.pt[.gz] [MORE ...]

Each argument is a run's exported scope state (`scopes.pt.gz` of a results folder; a run is
labelled by its folder's name). For each object group of session 15's `hand_tracking.py` and
each phase of the reference (lift, move, release, retreat), the mean over the group's frames
of that phase of the five envelopes kappa (I keypoints [cm], II object position [cm], III object
rotation [rad], IV surface vectors D [cm], V contact pairs); the share of the finished rollouts
through those frames that failed (N_fail / N_total, the ratio the envelopes are computed from:
kappa = clamp(kappa_init * N_fail / N_total, kappa_min, kappa_init)); and how many episodes ended
at those frames on each criterion, per 100 visits (the counts behind the prioritized starts).
All counts are the decayed ones of the run's last update. w/o RSE's envelopes are fixed (kappa_fixed of `EnvConfig`) and printed for reference.
Sessions 15-18 found w/o RSE seed 1 holding the thin objects (14 of 16 tube-and-bottle rollouts)
where no RSE run does (0-4), also with its uniform kinematic weight (session 18's floor-1
run); what is left of the difference is the envelopes and the start frames.
"""
import gzip
import io
import sys
from pathlib import Path

import numpy as np
import torch

from dexplore.data.corpus import load_corpus
from dexplore.env.config import EnvConfig

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # experiments/
from eval_phases import OBJECT_GROUPS  # noqa: E402

GROUPS = {**OBJECT_GROUPS, "all train": None}
PHASES = ("lift", "move", "release", "retreat")
UNIT = np.array([100.0, 100.0, 1.0, 100.0, 1.0])  # I, II, IV in cm


def load(path: Path) -> dict:
    raw = path.read_bytes()
    if path.suffix == ".gz":
        raw = gzip.decompress(raw)
    return torch.load(io.BytesIO(raw), weights_only=True)


def main(paths: list[str]) -> None:
    corpus = load_corpus(None)
    phases = {r.name: r.meta.get("phases", {}) for r in corpus.references}
    fixed = np.array(EnvConfig().kappa_fixed) * UNIT
    print("kappa I [cm] / II [cm] / III [rad] / IV [cm] / V [pairs]; rollouts through the frames that failed [%];"
          " episodes ended there on I / II / III / IV / V per 100 visits")
    print(f"w/o RSE (fixed): {' / '.join(f'{x:.2f}' for x in fixed)}")
    for p in map(Path, paths):
        s = load(p)
        names = list(s["sequence_names"])
        kappa = s["kappa"].numpy() * UNIT
        visits, fails, rollouts = s["visits"].numpy(), s["fails"].numpy(), s["rollouts"].numpy()
        print(f"\n== {p.parent.name} ({'RSE' if s['rse'] else 'w/o RSE'}, {s['updates']} updates)")
        for g, members in GROUPS.items():
            members = members or tuple(names)
            for ph in PHASES:
                k, v, f, r = [], [], [], []
                for n in members:
                    if n not in names or ph not in phases.get(n, {}):
                        continue
                    i = names.index(n)
                    a, b = phases[n][ph]
                    b = min(b, int(s["lengths"][i]) - 1)
                    k.append(kappa[i, a:b + 1])
                    v.append(visits[i, a:b + 1])
                    f.append(fails[i, a:b + 1])
                    r.append(rollouts[i, a:b + 1])
                if not k:
                    continue
                k, v, f, r = (np.concatenate(x) for x in (k, v, f, r))
                ended = 100.0 * f.sum(0) / max(v.sum(), 1e-9)
                failed = 100.0 * r[:, 1].sum() / max(r[:, 0].sum(), 1e-9)
                print(f"  {g:18s} {ph:8s} kappa {' / '.join(f'{x:5.2f}' for x in k.mean(0))}   "
                      f"failed {failed:5.1f} %   ended {' / '.join(f'{x:4.1f}' for x in ended)}")


if __name__ == "__main__":
    main(sys.argv[1:])
