"""e_D (the surface-vector RMS error the reward sees) and the surface-vector reward term R_D, every 4 steps of a
deterministic CPU rollout of named train sequences, as the env computes them:

    python surface_term.py RUN toothpaste_002,bottle_002
"""
import dataclasses, sys
from pathlib import Path
import numpy as np
import warp as wp
wp.config.quiet = True
from dexplore.assets import load_hand
from dexplore.learn.policy_file import load_policy
from dexplore.learn.run_folder import resolve_run
from dexplore.data.corpus import load_run_corpus
from dexplore.data.corpus import Corpus
from dexplore.env import DexploreEnv
import dexplore_kernels as dk
_, ckpt, cfg = resolve_run(Path(sys.argv[1]), "surface_term")
policy, _ = load_policy(ckpt, "cpu")
names = sys.argv[2].split(",")
train = load_run_corpus(cfg.corpus, cfg.references).split("train")
sub = Corpus(tuple(train.get(n) for n in names), tuple("train" for _ in names))
env_cfg = dataclasses.replace(cfg.env, device="cpu", world_count=len(names))
env = DexploreEnv(load_hand(cfg.env.hand), sub, env_cfg, dataclasses.replace(cfg.sim, randomize=False),
                  world_sequences=np.arange(len(names)))
obs = env.reset_for_evaluation(np.arange(len(names)))
if hasattr(policy, "bind"): policy.bind(env)
ti, ei = dk.REWARD_TERMS.index("surface_vectors"), dk.ERROR_TERMS.index("surface_vectors")
for t in range(60):
    obs, _, _, _ = env.step(policy(obs))
    e = env.errors.numpy(); r = env.reward_terms.numpy(); f = env.frame_tensor().cpu().numpy()
    if t % 4 == 0:  # step, then per sequence: reference frame, e_D, R_D and the keypoint RMS error e_J
        print(t, " | ".join(f"{n}: frame {f[i]} e_D {100 * e[i, ei]:.1f} cm R_D {r[i, ti]:.3f} e_J {100 * e[i, 0]:.1f} cm"
                            for i, n in enumerate(names)))
