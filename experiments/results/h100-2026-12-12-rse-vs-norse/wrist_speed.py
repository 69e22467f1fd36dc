"""The wrist speed the Inspire reaches at full wrist-residual action (one world on the CPU,
fingers open, moving straight up from cup_000's first frame), for several `wrist_pos_scale`
values and substeps; and the bundled corpus' reference wrist speeds per phase.

    python wrist_speed.py
"""
import collections

import warp as wp

wp.config.quiet = True
wp.config.log_level = wp.LOG_WARNING

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from dexplore.assets import load_hand
from dexplore.data.corpus import Corpus, load_corpus
from dexplore.env import DexploreEnv, EnvConfig
from dexplore.sim.config import SimConfig

corpus = load_corpus()
peaks = collections.defaultdict(list)
for r in corpus.split("train").references:
    v = np.linalg.norm(np.diff(r.wrist_pos, axis=0), axis=1) * r.fps
    for phase, (a, b) in r.meta["phases"].items():
        peaks[phase].append(v[a:max(a + 1, b)].max())
print("reference wrist speed, the peak of each train sequence's phase [m/s]:")
for phase, p in peaks.items():
    print(f"  {phase:<9} median {np.median(p):.2f}  max {np.max(p):.2f}")
sub = Corpus((corpus.get("cup_000"),))
print("robot wrist speed at full action (one axis), after 3 / 10 / 19 control steps [m/s]:")
for substeps in (4, 8):
    for scale in (0.02, 0.03, 0.04):
        env = DexploreEnv(load_hand("inspire"), sub, EnvConfig(world_count=1, device="cpu", action_smoothing=1.0),
                          SimConfig(world_count=1, substeps=substeps, randomize=False, wrist_pos_scale=scale))
        env.reset_for_evaluation(np.arange(1))
        wrist = env.world.torch_views()["wrist_pose"]
        up = Rotation.from_quat(wrist[0, 3:].numpy()).as_matrix().T @ np.array([0.0, 0.0, 1.0])  # world +z in the root frame
        axis = np.argmax(np.abs(up))
        act = torch.zeros(1, env.num_actions)
        act[:, 6:] = -1.0
        act[0, axis] = float(np.sign(up[axis]))
        pos = []
        for _ in range(20):
            env.step(act)
            pos.append(wrist[0, :3].clone().numpy())
        v = np.linalg.norm(np.diff(np.array(pos), axis=0), axis=1) * 30.0
        print(f"  substeps {substeps}, wrist_pos_scale {scale}: {v[2]:.2f} / {v[9]:.2f} / {v[-1]:.2f}")
