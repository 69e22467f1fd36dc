"""cup_002 replayed on the CPU with the w/o-RSE policy of session 8 (/work/runs_s8/norse):
alone, alone again, and beside cup_000 in either order; prints the frames played and how far
its object trajectory is from the first replay."""
import warp as wp

wp.config.quiet = True
wp.config.log_level = wp.LOG_WARNING
import dataclasses
from pathlib import Path

import numpy as np

from dexplore.assets import load_hand
from dexplore.learn.policy_file import load_policy
from dexplore.learn.run_folder import resolve_run
from dexplore.data.corpus import load_run_corpus
from dexplore.data.corpus import Corpus
from dexplore.eval.rollout import evaluate

_, ckpt, cfg = resolve_run(Path('/work/runs_s8/norse'), 'x')
policy, _ = load_policy(ckpt, 'cpu')
corpus = load_run_corpus(cfg.corpus, cfg.references); hand = load_hand(cfg.env.hand)
env_cfg = dataclasses.replace(cfg.env, device='cpu')
out = {}
for label, names in (('alone', ['cup_002']), ('alone again', ['cup_002']), ('with cup_000', ['cup_000', 'cup_002']), ('cup_000 after', ['cup_002', 'cup_000'])):
    sub = Corpus(tuple(corpus.get(n) for n in names))
    res = evaluate(policy, hand, sub, env_cfg, cfg.sim, record=True)
    i = names.index('cup_002')
    out[label] = res['rollouts'][i]['object_pose']
    print(label, 'played', res['sequences'][i]['frames_played'])
base = out['alone']
for label, o in out.items():
    d = np.abs(o[:len(base)] - base[:len(o)]).max(-1)
    first = np.flatnonzero(d > 1e-6)
    print(f'{label}: first frame differing > 1e-6: {first[0] if first.size else None}; diff at frames 0,1,5,20,60: ' + ' '.join('%.1e' % d[k] for k in (0, 1, 5, 20, 60) if k < len(d)))
