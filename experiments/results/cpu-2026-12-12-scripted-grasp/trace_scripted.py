"""Per-frame trace of experiments/scripted_tracking.py's tracker on chosen sequences (CPU, scale 1):
object height against the reference's, horizontal drift from the reference, wrist error, hand-object
contacts and each fingertip's distance to the surface [cm].

    python experiments/results/cpu-2026-12-12-scripted-grasp/trace_scripted.py box_000 T=60 [yaw=1] [flex=0.3] [effort=0.3] [close=2]

T: control steps to play (90). yaw overrides the thumb-yaw channel on every step; flex / pitch override the
closing value of the other finger channels / of the thumb-pitch channel; effort replaces the hand's finger
torque limit [N m]; close is how many frames before the reference contact the fingers close (6); lead how many
frames ahead the wrist aims (1); sim.FIELD=VALUE sets a SimConfig field; steps after `dense` print every
step (otherwise every third after step 24).
"""
import sys, pathlib, numpy as np, torch, warp as wp
wp.config.log_level = wp.LOG_WARNING
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2]))
from scripted_tracking import ScriptedTracker
from dexplore.assets import load_hand
from dexplore.data.corpus import Corpus, load_corpus
from dexplore.env import EnvConfig, DexploreEnv
from dexplore.sim.config import SimConfig
import dataclasses
names = sys.argv[1].split(',')
kw = dict(a.split('=') for a in sys.argv[2:])
simkw = {k[4:]: type(getattr(SimConfig(world_count=1), k[4:]))(v) for k, v in kw.items() if k.startswith('sim.')}
corpus = load_corpus(); sub = Corpus(tuple(corpus.get(n) for n in names))
hand = load_hand('inspire')
if 'effort' in kw: hand = dataclasses.replace(hand, finger_effort_limit=float(kw['effort']))
env = DexploreEnv(hand, sub, EnvConfig(world_count=len(names), device='cpu', action_smoothing=1.0), SimConfig(world_count=len(names), substeps=4, wrist_frame='world', randomize=False, **simkw))
obs = env.reset_for_evaluation(np.arange(len(names)))
tr = ScriptedTracker(lead=int(kw.get('lead', 1)), close_frames=int(kw.get('close', 6))); tr.bind(env)
bank = env.bank
for t in range(int(kw.get('T', 90))):
    a = tr(obs)
    if 'yaw' in kw: a[:, 6] = float(kw['yaw'])
    if 'flex' in kw: a[:, 7:] = torch.where(a[:, 7:] > 0, torch.full_like(a[:, 7:], float(kw['flex'])), a[:, 7:])
    if 'pitch' in kw: a[:, 7] = torch.where(a[:, 7] > 0, torch.full_like(a[:, 7], float(kw['pitch'])), a[:, 7])
    obs, *_ = env.step(a)
    f = env.frame.numpy(); seq = env.seq.numpy()
    op = env.world.object_pose.numpy(); ro = bank.obj_pose[seq, f]
    wr = env.world.wrist_pose.numpy(); rw = bank.root_pose[seq, f]
    c = env.contact.numpy(); sd = env.surf_dist.numpy()
    tips = env.fingertip_cols
    if (t % 3 == 0 and t > 24) or t > int(kw.get('dense', 999)):
        for i in range(len(names)):
            print(f"{names[i]} t{t:3d} f{f[i]:3d} objz {op[i,2]*100:6.2f} ref {ro[i,2]*100:6.2f} dxy {np.linalg.norm(op[i,:2]-ro[i,:2])*100:5.2f} "
                  f"wrist_err {np.linalg.norm(wr[i,:3]-rw[i,:3])*100:5.2f} contacts {int(c[i].sum()):2d} tipdist {' '.join('%4.1f'%(x*100) for x in sd[i,tips])} close {tr.close[seq[i], min(f[i]+1, bank.lengths[seq[i]]-1)]:.0f}")
