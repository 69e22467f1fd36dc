"""What letting go would be worth: replay a run's policy on the train split on the CPU (as
dexplore-eval plays it) twice, once as it is and once with every finger action channel forced
to -1 (fully open) from the reference's release phase on. The wrist stays the policy's.

    python release_override.py RUN

Prints each sequence whose outcome differs and both success rates. A sequence that fails as
it is and succeeds with the override failed only because the hand did not let go.
"""
import dataclasses
import sys
from pathlib import Path

import warp as wp

wp.config.quiet = True
import torch

from dexplore.assets import load_hand
from dexplore.learn.policy_file import load_policy
from dexplore.learn.run_folder import resolve_run
from dexplore.data.corpus import load_run_corpus
from dexplore.eval.rollout import evaluate


class OpenAtRelease:
    """The wrapped policy, with the finger channels at -1 once a world's frame reaches its
    sequence's release phase."""

    def __init__(self, policy, release_frames):
        self.policy, self.release = policy, torch.tensor(release_frames)

    def bind(self, env) -> None:
        self.env = env

    def __call__(self, obs):
        a = self.policy(obs).clone()
        seq = torch.as_tensor(self.env.seq.numpy()).long()
        late = self.env.frame_tensor().cpu() >= self.release[seq]
        a[late, 6:] = -1.0
        return a


run = Path(sys.argv[1])
_, ckpt, cfg = resolve_run(run, "release_override")
policy, _ = load_policy(ckpt, "cpu")
sub = load_run_corpus(cfg.corpus, cfg.references).split("train")
hand = load_hand(cfg.env.hand)
env_cfg, sim_cfg = dataclasses.replace(cfg.env, device="cpu"), cfg.sim
plain = evaluate(policy, hand, sub, env_cfg, sim_cfg)
release = [r.meta["phases"]["release"][0] for r in sub.references]
opened = evaluate(OpenAtRelease(policy, release), hand, sub, env_cfg, sim_cfg)
for a, b, f in zip(plain["sequences"], opened["sequences"], release):
    if a["success"] != b["success"] or a["frames_played"] != b["frames_played"]:
        print(f"{a['name']:<16} as is: success {a['success']!s:<5} played {a['frames_played']:>3} "
              f"({a['ended_by'] or '-'}); fingers open from frame {f}: success {b['success']!s:<5} "
              f"played {b['frames_played']:>3} ({b['ended_by'] or '-'})")
print(f"train success as is {plain['overall']['success_rate']:.1f} %, fingers opened at the release "
      f"{opened['overall']['success_rate']:.1f} %")
