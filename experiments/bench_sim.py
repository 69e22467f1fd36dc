"""Benchmark the hand-object world: our full control step (actions -> targets kernel, substeps,
read-outs, one CUDA graph) against bare Newton on the same model (only `substeps` x
`SolverMuJoCo.step` in a captured graph), for Inspire and Allegro with a 20-hull object, under
a grasp-like action sequence (fingers close on the object, then the wrist lifts).

    python experiments/bench_sim.py --device cuda:0 --worlds 1024 4096 16384 --substeps 2 4 8 \\
        --hands inspire allegro --out results.json
    python experiments/bench_sim.py --device cpu --worlds 4 --substeps 2      # smoke check
    python experiments/bench_sim.py --sim iterations=10 multiccd=false        # other solver settings

Prints env-steps/s (control steps x worlds per second) side by side and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import warp as wp

wp.config.log_level = wp.LOG_WARNING

from dexplore.assets.hands import load_hand  # noqa: E402
from dexplore.assets.objects import load_object  # noqa: E402
from dexplore.cli.errors import CliParser, fail  # noqa: E402
from dexplore.sim.config import SET_BY_CALLER, SimConfig, SimConfigError, parse_overrides  # noqa: E402
from dexplore.sim.world import HandObjectWorld  # noqa: E402


def _quat_from_matrix(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_quat()  # xyzw


def grasp_pose(world: HandObjectWorld, obj_radius: float, rest: np.ndarray):
    """Wrist poses (N, 7) that put every object between the open and the closed fingertips.

    Measured once in free air: fingertip centroid open (c_o) and closed (c_c) in the palm
    frame; the palm normal is their difference. The palm is turned to face down, fingers
    along world +x, and the object centre sits half way along the finger sweep, one object
    radius off the palm normal."""
    n = world.cfg.world_count
    J = world.finger_count
    lo, hi = world.layout.finger_lower, world.layout.finger_upper
    air = np.tile([0.0, 0.0, 0.5, 0, 0, 0, 1], (n, 1))
    obj = np.zeros((n, 7)); obj[:, 2] = rest; obj[:, 6] = 1
    tips = [world.keypoint_names.index(k.name) for k in world.hand.fingertips]
    world.reset(np.ones(n, bool), air, np.tile(np.clip(0.0, lo, hi), (n, 1)), obj)
    world.step()
    c_o = world.keypoints.numpy()[0, tips].mean(0) - world.wrist_pose.numpy()[0, :3]
    a = world.actions.numpy(); a[:, :6] = 0; a[:, 6:] = 1.0; world.actions.assign(a)
    for _ in range(15):
        world.step()
    c_c = world.keypoints.numpy()[0, tips].mean(0) - world.wrist_pose.numpy()[0, :3]
    along = c_o / np.linalg.norm(c_o)
    normal = c_c - c_o
    normal -= along * (normal @ along)
    normal /= np.linalg.norm(normal)
    third = np.cross(along, normal)
    # palm frame -> world: along -> +x, normal -> -z, third -> cross(+x, -z) = +y
    P = np.stack([along, normal, third], 1)
    W = np.stack([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]], 1)
    R = W @ P.T
    centre_palm = 0.5 * (c_o + c_c) + normal * obj_radius
    wrist = np.zeros((n, 7))
    wrist[:, :3] = np.stack([np.zeros(n), np.zeros(n), rest], 1) - R @ centre_palm
    wrist[:, 3:] = _quat_from_matrix(R)
    return wrist, obj


def grasp_actions(t: int, A: int, n: int) -> np.ndarray:
    """Control step t of a 60-step cycle: hold open 10, close over 30, lift 20."""
    a = np.zeros((n, 6 + A), np.float32)
    phase = t % 60
    a[:, 6:] = -1.0 + 2.0 * min(max(phase - 10, 0) / 30.0, 1.0)
    if phase >= 40:
        a[:, 2] = 0.25
    return a


def run_config(world, wrist, obj, fq, substeps: int, steps: int) -> dict:
    """Time our control step and bare Newton on the same model, from the same start state,
    under the same grasp: bare Newton replays the PD targets our step produced (recorded in
    an untimed pass), so both simulate the same contacts."""
    world.set_substeps(substeps)
    n = world.cfg.world_count
    A = world.action_dim - 6
    dev = world.cfg.device
    seq = [wp.array(grasp_actions(t, A, n), dtype=float, device=dev) for t in range(60)]
    mask = np.ones(n, bool)
    # untimed pass: check that the sequence really grasps, and record the PD targets of every step
    world.reset(mask, wrist, fq, obj)
    touched = np.zeros(n, bool)
    targets = []
    for t in range(60):
        wp.copy(world.actions, seq[t])
        world.step()
        targets.append(wp.clone(world.control.joint_target_q))
        touched |= world.contacts.numpy()[:, 1:].any(axis=1)  # a finger body (not the palm) on the object
    touch = float(touched.mean())

    # ours: actions -> targets, substeps, read-outs (one graph per step)
    world.reset(mask, wrist, fq, obj)
    for t in range(5):
        wp.copy(world.actions, seq[t]); world.step()
    wp.synchronize_device(dev)
    t0 = time.perf_counter()
    for t in range(steps):
        wp.copy(world.actions, seq[(t + 5) % 60])
        world.step()
    wp.synchronize_device(dev)
    ours = time.perf_counter() - t0
    diverged = int(world.diverged.numpy().sum())

    # bare Newton: the same model, state and targets, only the solver steps
    s0, s1, ctl, solver, dt = world.state, world._state_1, world.control, world.solver, world.cfg.physics_dt

    def bare():
        a, b = s0, s1
        for _ in range(substeps):
            solver.step(a, b, ctl, None, dt)
            a, b = b, a
        if a is not s0:  # odd substeps: the result must end in s0, as ours does
            for name in ("joint_q", "joint_qd", "body_q", "body_qd"):
                wp.copy(getattr(s0, name), getattr(a, name))

    world.reset(mask, wrist, fq, obj)
    graph = None
    if wp.get_device(dev).is_cuda:
        with wp.ScopedDevice(dev), wp.ScopedCapture() as cap:
            bare()
        graph = cap.graph
        world.reset(mask, wrist, fq, obj)
    for t in range(5):
        wp.copy(ctl.joint_target_q, targets[t])
        wp.capture_launch(graph) if graph is not None else bare()
    wp.synchronize_device(dev)
    t0 = time.perf_counter()
    for t in range(steps):
        wp.copy(ctl.joint_target_q, targets[(t + 5) % 60])
        wp.capture_launch(graph) if graph is not None else bare()
    wp.synchronize_device(dev)
    raw = time.perf_counter() - t0
    return {"substeps": substeps, "steps": steps, "ours_env_steps_per_s": n * steps / ours,
            "bare_env_steps_per_s": n * steps / raw, "ours_ms_per_step": 1e3 * ours / steps,
            "bare_ms_per_step": 1e3 * raw / steps, "overhead_pct": 100.0 * (ours / raw - 1.0),
            "worlds_touching_frac": touch, "diverged_worlds": diverged}


def sim_overrides(items: list[str]) -> dict:
    """``KEY=VALUE`` strings -> SimConfig fields, values coerced to the field's type
    (`dexplore.sim.parse_overrides`; substeps has its own flag here)."""
    try:
        return parse_overrides(items, fixed=SET_BY_CALLER + ("substeps",))
    except SimConfigError as e:
        fail("bench_sim.py", str(e))


def main():
    ap = CliParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--worlds", type=int, nargs="+", default=[1024, 4096, 16384])
    ap.add_argument("--substeps", type=int, nargs="+", default=[2, 4, 8])
    ap.add_argument("--hands", nargs="+", default=["inspire", "allegro"])
    ap.add_argument("--object", default="mug", help="library object (20 CoACD hulls)")
    ap.add_argument("--steps", type=int, default=None, help="timed control steps (default 60 GPU, 6 CPU)")
    ap.add_argument("--out", default=None, help="JSON, rewritten after every row")
    ap.add_argument("--sim", nargs="*", default=[], metavar="KEY=VALUE", help="SimConfig overrides")
    args = ap.parse_args()
    overrides = sim_overrides(args.sim)
    steps = args.steps or (6 if args.device == "cpu" else 60)
    obj_asset = load_object(args.object, max_hulls=20)
    hulls = len(obj_asset.hulls)
    if overrides.get("hull_rule") == "shape":
        from dexplore.assets.hull_rule import HullRule, rule_hulls

        d = SimConfig(world_count=1)
        rule = HullRule(overrides.get("hull_convex_solidity", d.hull_convex_solidity),
                        overrides.get("hull_tolerance", d.hull_tolerance), overrides.get("hull_max", d.hull_max))
        hulls = len(rule_hulls(obj_asset.mesh, obj_asset.hulls, rule, name=obj_asset.name))
    print(f"object {args.object}: {hulls} convex hulls; device {wp.get_device(args.device).name}"
          + (f"; solver overrides {overrides}" if overrides else ""))
    radius = float(np.linalg.norm(obj_asset.mesh.extents[:2]) / 2)
    results = []
    print(f"{'hand':8s} {'N':>6s} {'sub':>3s} {'ours env-st/s':>14s} {'bare env-st/s':>14s} {'ovh%':>6s} "
          f"{'touch':>5s} {'build s':>8s}")
    for hand_name in args.hands:
        hand = load_hand(hand_name)
        for n in args.worlds:
            # the scripted grasp lifts along world z: world-frame wrist residuals
            cfg = SimConfig(world_count=n, device=args.device, substeps=args.substeps[0], seed=0,
                            **{"wrist_frame": "world", **overrides})
            t0 = time.perf_counter()
            world = HandObjectWorld.build(hand, [obj_asset], np.zeros(n, np.int64), cfg)
            build_s = time.perf_counter() - t0
            rest = obj_asset.rest_height * world.randomization.shape_scale
            wrist, obj = grasp_pose(world, radius * 0.5, rest)
            fq = np.tile(np.clip(0.0, world.layout.finger_lower, world.layout.finger_upper), (n, 1))
            for sub in args.substeps:
                r = run_config(world, wrist, obj, fq, sub, steps)
                r.update(hand=hand_name, worlds=n, device=args.device, device_name=wp.get_device(args.device).name,
                         build_s=build_s, build_times=world.build_times, hulls=len(obj_asset.hulls),
                         sim_overrides=overrides)
                results.append(r)
                if args.out:  # after every row, so a call cut short keeps what it measured
                    with open(args.out, "w") as f:
                        json.dump(results, f, indent=1)
                print(f"{hand_name:8s} {n:6d} {sub:3d} {r['ours_env_steps_per_s']:14.0f} "
                      f"{r['bare_env_steps_per_s']:14.0f} {r['overhead_pct']:6.1f} {r['worlds_touching_frac']:5.2f} "
                      f"{build_s:8.1f}", flush=True)
            del world


if __name__ == "__main__":
    main()
