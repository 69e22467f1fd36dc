import sys, numpy as np, warp as wp
sys.path.insert(0, "experiments")
import bench_sim as B
from dexplore.assets.hands import load_hand
from dexplore.assets.objects import load_object
from dexplore.sim.config import SimConfig
from dexplore.sim.world import HandObjectWorld
obj_asset = load_object("mug", max_hulls=20)
radius = float(np.linalg.norm(obj_asset.mesh.extents[:2]) / 2)
hand_name = sys.argv[1]; cone = sys.argv[2]; n = int(sys.argv[3])
cfg = SimConfig(world_count=n, device="cpu", substeps=4, seed=0, wrist_frame="world", cone=cone)
world = HandObjectWorld.build(load_hand(hand_name), [obj_asset], np.zeros(n, np.int64), cfg)
rest = obj_asset.rest_height * world.randomization.shape_scale
wrist, obj = B.grasp_pose(world, radius * 0.5, rest)
fq = np.tile(np.clip(0.0, world.layout.finger_lower, world.layout.finger_upper), (n, 1))
world.reset(np.ones(n, bool), wrist, fq, obj)
A = world.action_dim - 6
maxlift = np.zeros(n); minz = np.zeros(n); maxxy = np.zeros(n)
for t in range(60):
    world.actions.assign(B.grasp_actions(t, A, n))
    world.step()
    p = world.object_pose.numpy()
    maxlift = np.maximum(maxlift, p[:, 2] - rest); minz = np.minimum(minz, p[:, 2] - rest)
    maxxy = np.maximum(maxxy, np.linalg.norm(p[:, :2] - obj[:, :2], axis=1))
    if t % 10 == 9 or t > 50:
        print(t, np.round(100 * (p[:, 2] - rest), 1)[:8], "xy", np.round(100*np.linalg.norm(p[:, :2] - obj[:, :2], axis=1), 1)[:8], flush=True)
print(hand_name, cone, "max lift cm", np.round(100*maxlift,1), "min z cm", np.round(100*minz,1), "max xy cm", np.round(100*maxxy,1))
print("scale", world.randomization.shape_scale, "friction", getattr(world.randomization, "friction_scale", None))
