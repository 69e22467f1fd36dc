"""Replay a policy on the 7 retreat-failing sequences with the object's material changed."""
import dataclasses, sys
from pathlib import Path
import torch, warp as wp
wp.config.quiet = True
from dexplore.assets import load_hand
from dexplore.learn.policy_file import load_policy
from dexplore.learn.run_folder import resolve_run
from dexplore.data.corpus import load_run_corpus
from dexplore.data.corpus import Corpus
from dexplore.eval.rollout import evaluate

NAMES = sys.argv[2].split(",")
run = Path(sys.argv[1])
_, ckpt, cfg = resolve_run(run, "material")
policy, _ = load_policy(ckpt, "cpu")
full = load_run_corpus(cfg.corpus, cfg.references)
sub = Corpus(tuple(full.get(n) for n in NAMES), tuple("train" for _ in NAMES))
hand = load_hand(cfg.env.hand)
env_cfg = dataclasses.replace(cfg.env, device="cpu")

class Open:
    def __init__(self, policy, frames): self.policy, self.rel = policy, torch.tensor(frames)
    def bind(self, env): self.env = env
    def __call__(self, obs):
        a = self.policy(obs).clone()
        seq = torch.as_tensor(self.env.seq.numpy()).long()
        late = self.env.frame_tensor().cpu() >= self.rel[seq]
        a[late, 6:] = -1.0
        return a

rel = [r.meta["phases"]["release"][0] for r in sub.references]
variants = [("as is", {}, False), ("density x4", {"density": cfg.sim.density * 4}, False),
            ("friction 0.45", {"friction": cfg.sim.friction * 0.5}, False),
            ("open at release", {}, True), ("open + density x4", {"density": cfg.sim.density * 4}, True)]
for label, kw, op in variants:
    sim = dataclasses.replace(cfg.sim, **kw)
    pol = Open(policy, rel) if op else policy
    res = evaluate(pol, hand, sub, env_cfg, sim)
    cells = " ".join(f"{s['name']}:{'OK' if s['success'] else s['ended_by'][:8] + '@' + str(s['frames_played'])}" for s in res["sequences"])
    print(f"{label:<18} {res['overall']['success_rate']:5.1f} %  {cells}", flush=True)
