# How many contacts MuJoCo Warp carries with a 5-mm and a 1-mm contact gap, and how many constraint rows
# they give, while the 840-s policy plays 32 worlds on the CPU (session 20):
#   python contact_count.py 0.005; python contact_count.py 0.001
# (reads the policy from /work/runs_s20/rse_it5_s1_840, where collect.sh unpacked it: pass another
# folder by editing the path). Steps 21-80 are counted.
import sys, numpy as np, torch, warp as wp
wp.config.quiet = True
sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[3] / "experiments"))
from bench_train import TrainedPolicy
from dexplore.assets import load_hand
from dexplore.data.corpus import load_corpus
from dexplore.env import DexploreEnv, EnvConfig
from dexplore.sim.config import SimConfig
gap = float(sys.argv[1])
n = 32
env = DexploreEnv(load_hand("inspire"), load_corpus().split("train"), EnvConfig(hand="inspire", world_count=n, device="cpu"),
                  SimConfig(world_count=n, substeps=4, iterations=5, ls_iterations=5, contact_gap=gap))
env.reset()
pol = TrainedPolicy("/work/runs_s20/rse_it5_s1_840", env, "cpu")
d = env.world.solver.mjw_data
counts, efc = [], []
with torch.no_grad():
    for i in range(80):
        env.step(pol.action())
        if i >= 20:
            counts.append(int(d.nacon.numpy()[0]))
            efc.append(int(d.nefc.numpy().sum()) if hasattr(d, "nefc") else -1)
print(f"gap {gap}: contacts per step (all {n} worlds) mean {np.mean(counts):.0f}, max {max(counts)}; constraint rows mean {np.mean(efc):.0f}")
