"""Benchmark the per-world depth camera (`dexplore.sim.camera.WorldCamera`): images per second at
given world counts, and where the time goes (BVH refit + Newton ray tracing, back-projection,
farthest-point sampling), for each of Newton's render orders; beside it, the floor of a ray
caster of our own: `dexplore_kernels.mesh_depth`, one `wp.mesh_query_ray` per pixel against the
object's hulls alone (no hand, no table), the least such a caster would have to do.

    python experiments/bench_camera.py --device cuda:0 --worlds 1024 4096 --size 64 64 --out cam.json
    python experiments/bench_camera.py --device cpu --worlds 2 4 --size 32 32 --reps 3     # toy size

Scene: the Inspire hand palm-down over a library object (20 CoACD hulls) on the table, the hand
and object in view; cameras drawn at random per world (`CameraConfig` defaults). On CUDA the
full capture is timed as a replayed CUDA graph (as the env runs it) and eagerly; the parts are
timed eagerly with a device synchronize around each.

Why Newton's ray tracer (`newton.sensors.SensorCamera`) and not a ray caster of ours: it traces
one BVH over every shape of every world (each view only its own world's shapes), handles every
shape type the hand files use (boxes, capsules, spheres, cylinders, triangle meshes, convex
hulls) and returns the hit shape per pixel, with no host work per call (graph-capturable). A
caster of ours would need its own ray test per shape type and its own per-world acceleration
structure to be correct for every hand. The choice stands if the tracer, drawing every shape,
costs about what the object-only floor costs: then a caster of ours could save little.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np
import warp as wp

wp.config.log_level = wp.LOG_WARNING

from dexplore.assets.hands import load_hand  # noqa: E402
from dexplore.assets.objects import load_object  # noqa: E402
from dexplore.cli.errors import CliParser, fail  # noqa: E402
from dexplore.sim.camera import CameraConfig, WorldCamera  # noqa: E402
from dexplore.sim.config import SimConfig  # noqa: E402
from dexplore.sim.world import HandObjectWorld  # noqa: E402

import dexplore_kernels.depth as dkd  # noqa: E402
import dexplore_kernels.points as dkp  # noqa: E402

PALM_DOWN = (0.0, math.sqrt(0.5), 0.0, math.sqrt(0.5))


def _timed(fn, reps: int, dev) -> float:
    """Median wall time [s] of ``fn`` over ``reps`` calls, each synchronized (the median, since
    other work on a shared machine makes single calls slow)."""
    fn()
    wp.synchronize_device(dev)
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        wp.synchronize_device(dev)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def hull_mesh(obj, device) -> wp.Mesh:
    """The object's convex hulls as one triangle mesh (object frame, unscaled): what the tracer draws."""
    verts, faces, base = [], [], 0
    for v, f in obj.hulls:
        verts.append(np.asarray(v, np.float32))
        faces.append(np.asarray(f, np.int32).reshape(-1, 3) + base)
        base += len(v)
    return wp.Mesh(points=wp.array(np.concatenate(verts), dtype=wp.vec3, device=device),
                   indices=wp.array(np.concatenate(faces).ravel(), dtype=wp.int32, device=device))


def bench(world, cfg: CameraConfig, order, reps: int, mesh: wp.Mesh) -> dict:
    dev = world.cfg.device
    cam = WorldCamera(world, cfg, seed=0)
    cam.render_config.render_order = order
    n = world.cfg.world_count
    state, model = world.state, world.model

    def render():
        with wp.ScopedDevice(dev):
            model.bvh_refit_shapes(state)
            cam.sensor.update(state, cam.cam_pose, cam.rays, forward_depth_image=cam.depth,
                              shape_index_image=cam.shape_index, render_config=cam.render_config,
                              sync_deformables=False)

    def back_project():
        dkd.depth_to_points(cam.depth, cam.shape_index, cam.shape_label, cam.cam_pose, cam.intrinsics,
                            cfg.point_noise, cam.seed, cam._frame, cam._cand_points, cam._cand_label)

    def sample():  # in-place compaction leaves the same candidate set: repeated calls do equal work
        dkp.farthest_points(cam._cand_points, cam._cand_label, cam._start, cam._dist, cam._points_v,
                            cam.point_label, cam.valid_count)

    mesh_ids = wp.array([mesh.id], dtype=wp.uint64, device=dev)
    obj_index = wp.zeros(n, dtype=wp.int32, device=dev)
    mesh_out = wp.zeros_like(cam.depth)

    def own_object_only():  # the floor of a caster of ours: the object alone, no hand, no table, no BVH over shapes
        dkd.mesh_depth(mesh_ids, obj_index, world._readout.object_pose, world.object_scale, cam.cam_pose, cam.rays,
                       mesh_out)

    t_render = _timed(render, reps, dev)
    t_mesh = _timed(own_object_only, reps, dev)
    t_back = _timed(back_project, reps, dev)
    back_project()
    t_fps = _timed(sample, reps, dev)
    t_eager = _timed(cam.capture, reps, dev)
    t_graph = None
    if wp.get_device(dev).is_cuda:
        with wp.ScopedDevice(dev):
            with wp.ScopedCapture() as cap:
                cam.capture()
        t_graph = _timed(lambda: wp.capture_launch(cap.graph), reps, dev)
    cnt = cam.valid_count.numpy()
    lab = cam.point_label.numpy()
    best = t_graph if t_graph is not None else t_eager
    return {"worlds": n, "width": cfg.width, "height": cfg.height, "num_points": cfg.num_points,
            "render_order": order.name, "render_ms": 1e3 * t_render, "own_object_only_ms": 1e3 * t_mesh, "back_project_ms": 1e3 * t_back,
            "fps_ms": 1e3 * t_fps, "capture_eager_ms": 1e3 * t_eager,
            "capture_graph_ms": None if t_graph is None else 1e3 * t_graph,
            "images_per_s": n / best, "mean_valid_points": float(cnt.mean()),
            "object_point_frac": float((lab == 1).sum() / max(1, cnt.sum())),
            "worlds_seeing_nothing": int((cnt == 0).sum())}


def main():
    ap = CliParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--worlds", type=int, nargs="+", default=[1024, 4096])
    ap.add_argument("--size", type=int, nargs=2, default=[64, 64], metavar=("W", "H"))
    ap.add_argument("--points", type=int, default=512)
    ap.add_argument("--orders", nargs="+", default=["PIXEL_PRIORITY", "VIEW_PRIORITY", "TILED"])
    ap.add_argument("--hand", default="inspire")
    ap.add_argument("--object", default="mug")
    ap.add_argument("--reps", type=int, default=None, help="timed calls per row (default 20 GPU, 3 CPU)")
    ap.add_argument("--out", default=None, help="JSON, rewritten after every row")
    args = ap.parse_args()
    reps = args.reps or (3 if args.device == "cpu" else 20)
    cfg = CameraConfig(width=args.size[0], height=args.size[1], num_points=args.points, frame="root")
    try:
        cfg.validate()
        orders = [WorldCamera.RenderOrder[o] for o in args.orders]
    except (ValueError, KeyError) as e:
        fail("bench_camera.py", str(e))
    hand, obj = load_hand(args.hand), load_object(args.object, max_hulls=20)
    name = wp.get_device(args.device).name
    print(f"{args.hand} + {args.object} ({len(obj.hulls)} hulls), {cfg.width}x{cfg.height} px, N={cfg.num_points}; "
          f"device {name}")
    print(f"{'worlds':>6s} {'order':>14s} {'render ms':>9s} {'obj-only':>8s} {'backpr ms':>9s} {'fps ms':>8s} {'eager ms':>8s} "
          f"{'graph ms':>8s} {'images/s':>10s} {'pts/world':>9s} {'obj frac':>8s}")
    rows = []
    for n in args.worlds:
        world = HandObjectWorld.build(hand, [obj], np.zeros(n, np.int64), SimConfig(world_count=n, device=args.device))
        rest = obj.rest_height * world.randomization.shape_scale
        pose = np.zeros((n, 7)); pose[:, 2] = rest; pose[:, 6] = 1.0
        wrist = np.tile([0.1, 0.0, 0.16, *PALM_DOWN], (n, 1))
        fq = np.tile(np.clip(0.0, world.layout.finger_lower, world.layout.finger_upper), (n, 1))
        world.reset(np.ones(n, bool), wrist, fq, pose)
        mesh = hull_mesh(obj, args.device)
        for order in orders:
            r = bench(world, cfg, order, reps, mesh)
            r.update(device=args.device, device_name=name, hand=args.hand, object=args.object, reps=reps)
            rows.append(r)
            g = "-" if r["capture_graph_ms"] is None else f"{r['capture_graph_ms']:.2f}"
            print(f"{n:6d} {order.name:>14s} {r['render_ms']:9.2f} {r['own_object_only_ms']:8.2f} {r['back_project_ms']:9.2f} {r['fps_ms']:8.2f} "
                  f"{r['capture_eager_ms']:8.2f} {g:>8s} {r['images_per_s']:10.0f} {r['mean_valid_points']:9.1f} "
                  f"{r['object_point_frac']:8.2f}")
            if args.out:  # after every row, so a call cut short keeps what it measured
                with open(args.out, "w") as f:
                    json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
