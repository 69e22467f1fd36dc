"""Benchmark of the dexplore_kernels step kernels, and the nearest-surface kernel against a
pure-torch brute force over surface samples.

    python experiments/bench_kernels.py --device cuda:0 --worlds 4096 16384 --out results.json
    python experiments/bench_kernels.py --device cpu --worlds 8 --replays 3      # smoke test

Per world count: builds a synthetic scene (M object meshes, K robot keypoints, B contact bodies,
S reference sequences of F frames), times each kernel wrapper the env and its world run per step
(the world's read-outs, D at the P = K + B query points the env uses, the reward, terminations,
scopes, start sampling, observations), D at the K keypoints alone for comparison (the cost of
querying every hand body), and the whole per-step sequence
(on CUDA: one captured graph per item, warm-up first, mean over ``--replays`` replays between
``wp.synchronize`` calls; on CPU: plain calls), then times the torch brute force (min over
``--surface-samples`` area-uniform samples per object, chunked ``torch.cdist``) and reports
the max distance error of both against trimesh's exact closest point on a subset of queries.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import trimesh
import warp as wp
from scipy.spatial.transform import Rotation

wp.config.log_level = wp.LOG_WARNING
import dexplore_kernels as dk  # noqa: E402

DQ, A, K, B, KH, MK, MC, S, F, HORIZONS, CONTACTS_PER_WORLD = 12, 12, 16, 16, 21, 5, 5, 8, 200, (1, 2, 4, 8), 8
P = K + B  # D query points: the keypoints, then every hand body's joint frame
NQ, NQD = 6 + DQ + 7, 6 + DQ + 6  # coordinates / DoFs per world: wrist, fingers, free object
PER = B + 2  # bodies per world: the hand bodies, the object, the table


def make_meshes():
    shapes = [trimesh.creation.icosphere(subdivisions=3, radius=0.04),
              trimesh.creation.box(extents=(0.08, 0.05, 0.12)),
              trimesh.creation.torus(major_radius=0.04, minor_radius=0.015, major_sections=32, minor_sections=16),
              trimesh.creation.capsule(height=0.1, radius=0.025, count=(24, 24))]
    return shapes


def build(n, device, meshes_tm, rng):
    """All arrays of one synthetic step at ``n`` worlds, on ``device``."""
    def arr(x, dtype):
        return wp.array(np.asarray(x), dtype=dtype, device=device)

    quat = lambda *sh: Rotation.random(int(np.prod(sh)), random_state=rng).as_quat().reshape(*sh, 4)
    pose = lambda *sh: np.concatenate([rng.normal(0, 0.05, (*sh, 3)) + [0, 0, 0.1], quat(*sh)], -1)
    wp_meshes = [wp.Mesh(points=arr(m.vertices.astype(np.float32), wp.vec3),
                         indices=arr(m.faces.astype(np.int32).ravel(), wp.int32)) for m in meshes_tm]
    d = {"meshes": wp_meshes}
    d["mesh_ids"] = arr([m.id for m in wp_meshes], wp.uint64)
    d["obj_index"] = arr(rng.integers(0, len(wp_meshes), n), wp.int32)
    d["obj_pose"] = arr(pose(n), wp.transform)
    d["obj_scale"] = arr(rng.uniform(0.8, 1.2, n), wp.float32)
    d["root_pose"] = arr(pose(n), wp.transform)
    d["root_vel"] = arr(rng.normal(size=(n, 6)), wp.spatial_vector)
    d["obj_vel"] = arr(rng.normal(size=(n, 6)), wp.spatial_vector)
    # bodies around each world's object: hand bodies 0..B-1, object B, table B+1 (one shape each)
    body_pos = np.repeat(d["obj_pose"].numpy()[:, None, :3], PER, 1) + rng.normal(0, 0.06, (n, PER, 3))
    d["body_q"] = arr(np.concatenate([body_pos, quat(n, PER)], -1).reshape(-1, 7), wp.transform)
    d["body_qd"] = arr(rng.normal(size=(n * PER, 6)), wp.spatial_vector)
    d["body_world_start"] = arr(np.arange(n) * PER, wp.int32)
    d["kp_body"] = arr(rng.integers(0, B, K), wp.int32)
    d["kp_offset"] = arr(rng.normal(0, 0.02, (K, 3)), wp.vec3)
    d["d_body"] = arr(np.r_[d["kp_body"].numpy(), np.arange(B)], wp.int32)
    d["d_offset"] = arr(np.r_[d["kp_offset"].numpy(), np.zeros((B, 3))], wp.vec3)
    d["bodies"] = arr(np.arange(B), wp.int32)
    d["finger_q"] = arr(6 + np.arange(DQ), wp.int32)
    d["kp"] = wp.zeros((n, K), dtype=wp.vec3, device=device)
    d["points"] = wp.zeros((n, P), dtype=wp.vec3, device=device)
    dk.keypoints_from_bodies(d["body_q"], d["body_world_start"], d["kp_body"], d["kp_offset"], d["kp"])
    dk.keypoints_from_bodies(d["body_q"], d["body_world_start"], d["d_body"], d["d_offset"], d["points"])
    d["vec"], d["dist"] = wp.zeros((n, P), dtype=wp.vec3, device=device), wp.zeros((n, P), dtype=float, device=device)
    d["vec_k"], d["dist_k"] = wp.zeros((n, K), dtype=wp.vec3, device=device), wp.zeros((n, K), dtype=float, device=device)
    d["pose1"], d["vel1"] = wp.zeros(n, dtype=wp.transform, device=device), wp.zeros(n, dtype=wp.spatial_vector, device=device)
    d["pose2"], d["vel2"] = wp.zeros(n, dtype=wp.transform, device=device), wp.zeros(n, dtype=wp.spatial_vector, device=device)
    d["body_pose"] = wp.zeros((n, B), dtype=wp.transform, device=device)
    d["joint_q"] = arr(rng.uniform(-1, 1, n * NQ).astype(np.float32), wp.float32)
    d["joint_qd"] = arr(rng.uniform(-1, 1, n * NQD).astype(np.float32), wp.float32)
    d["default_q"] = arr(np.zeros(n * NQ, np.float32), wp.float32)
    d["warm_start"] = wp.zeros((n, NQD), dtype=float, device=device)
    d["art_world"], d["art_mask"] = arr(np.arange(n), wp.int32), wp.zeros(n, dtype=wp.bool, device=device)
    # MuJoCo-style contact list: random (hand body, object) geom pairs, some farther than the threshold
    c = n * CONTACTS_PER_WORLD
    d["contact_count"] = arr([c], wp.int32)
    d["geom"] = arr(np.stack([rng.integers(0, B, c), np.full(c, B)], 1), wp.vec2i)
    d["cdist"] = arr(rng.uniform(-0.005, 0.01, c).astype(np.float32), wp.float32)
    d["cworld"] = arr(rng.integers(0, n, c), wp.int32)
    d["geom_to_shape"] = arr(np.arange(n * PER).reshape(n, PER), wp.int32)
    d["shape_body"] = arr(np.arange(n * PER), wp.int32)
    d["body_slot"] = arr(np.r_[np.arange(B), -1, -1], wp.int32)
    d["contact"] = wp.zeros((n, B), dtype=float, device=device)
    f32 = lambda sh: arr(rng.normal(size=sh).astype(np.float32), wp.float32)
    d["jq"], d["qd"], d["pqd"], d["act"], d["pact"] = f32((n, DQ)), f32((n, DQ)), f32((n, DQ)), f32((n, A)), f32((n, A))
    d["seq"] = arr(rng.integers(0, S, n), wp.int32)
    d["frame"] = arr(rng.integers(0, F - 1, n), wp.int32)
    d["ref"] = dk.ReferenceArrays(
        keypoints=arr(rng.normal(0, 0.1, (S, F, KH, 3)), wp.vec3), wrist_rot=arr(quat(S, F), wp.quat),
        obj_pose=arr(pose(S, F), wp.transform), surf_vec=arr(rng.normal(0, 0.05, (S, F, KH, 3)), wp.vec3),
        surf_dist=arr(rng.uniform(0, 0.3, (S, F, KH)), wp.float32),
        contact=arr(rng.integers(0, 2, (S, F, KH)), wp.float32), manip=arr(rng.integers(0, 2, (S, F)), wp.int32),
        length=arr(np.full(S, F), wp.int32))
    d["kmap"] = dk.KeypointMap(robot=arr(np.arange(MK), wp.int32), ref=arr([4, 8, 12, 16, 20], wp.int32),
                               contact_robot=arr(np.arange(MC), wp.int32), contact_ref=arr([4, 8, 12, 16, 20], wp.int32))
    d["weights"], d["lambdas"] = arr(np.ones(9), wp.float32), arr(np.full(9, 5.0), wp.float32)
    d["terms"], d["reward"] = wp.zeros((n, 9), dtype=float, device=device), wp.zeros(n, dtype=float, device=device)
    d["errors"] = wp.zeros((n, 5), dtype=float, device=device)
    d["envelope"] = wp.full((S, F, 5), 0.1, dtype=float, device=device)
    d["diverged"], d["enabled"] = wp.zeros(n, dtype=wp.int32, device=device), wp.ones(5, dtype=wp.int32, device=device)
    d["mismatch"], d["done"] = wp.zeros(n, dtype=wp.int32, device=device), wp.zeros(n, dtype=wp.int32, device=device)
    d["time_out"], d["criterion"] = wp.zeros(n, dtype=wp.int32, device=device), wp.zeros((n, 7), dtype=wp.int32, device=device)
    d["visits"], d["fails"] = wp.zeros((S, F), dtype=float, device=device), wp.zeros((S, F, 5), dtype=float, device=device)
    d["rollouts"] = wp.zeros((S, F, 7), dtype=float, device=device)
    d["eplen"] = wp.array(rng.integers(1, 30, n).astype(np.int32), dtype=wp.int32, device=device)
    d["weights_f"], d["cdf"] = wp.zeros((S, F), dtype=float, device=device), wp.zeros((S, F), dtype=float, device=device)
    d["rng"], d["uniforms"] = wp.zeros(1, dtype=wp.int32, device=device), wp.zeros(n, dtype=float, device=device)
    d["horizons"] = arr(HORIZONS, wp.int32)
    d["obs"] = wp.zeros((n, dk.obs_dim(DQ, A, K, B, MK, MC, KH, HORIZONS, surface_point_count=P)), dtype=float,
                        device=device)
    dk.start_weights(d["visits"], d["fails"], d["ref"].length, d["weights_f"], d["cdf"])
    return d


def step_items(d):
    """(name, callable) per kernel of one env step, then "all (one step)" running those, then
    D at the keypoints alone (not part of the step: the comparison for D at every hand body)."""
    bq, bqd, bws = d["body_q"], d["body_qd"], d["body_world_start"]
    items = [
        ("world_bodies (wrist, object)", lambda: (dk.world_bodies(bq, bqd, bws, 0, d["pose1"], d["vel1"]),
                                                  dk.world_bodies(bq, bqd, bws, B, d["pose2"], d["vel2"]))),
        ("gather_joints", lambda: dk.gather_joints(d["joint_q"], d["joint_qd"], NQ, NQD, d["finger_q"], d["jq"], d["qd"])),
        ("keypoints_from_bodies", lambda: dk.keypoints_from_bodies(bq, bws, d["kp_body"], d["kp_offset"], d["kp"])),
        ("body_poses", lambda: dk.body_poses(bq, bws, d["bodies"], d["body_pose"])),
        ("contacts_from_mujoco", lambda: dk.contacts_from_mujoco(d["contact_count"], d["geom"], d["cdist"], d["cworld"],
                                                                 d["geom_to_shape"], d["shape_body"], bws, B,
                                                                 d["body_slot"], 0.005, d["contact"])),
        ("check_divergence", lambda: (dk.check_divergence(d["joint_q"], d["joint_qd"], d["default_q"], NQ, NQD, 3, 1e3,
                                                          1e4, d["diverged"], d["warm_start"]),
                                      dk.world_flags_to_mask(d["diverged"], d["art_world"], d["art_mask"]))),
        ("surface_points", lambda: dk.keypoints_from_bodies(bq, bws, d["d_body"], d["d_offset"], d["points"])),
        ("surface_vectors", lambda: dk.surface_vectors(d["points"], d["obj_index"], d["mesh_ids"], d["obj_pose"],
                                                       d["obj_scale"], 0.5, d["vec"], d["dist"])),
        ("compute_rewards", lambda: dk.compute_rewards(d["seq"], d["frame"], d["kp"], d["root_pose"], d["obj_pose"],
                                                       d["vec"], d["contact"], d["act"], d["pact"], d["qd"], d["pqd"],
                                                       1 / 30, d["ref"], d["kmap"], d["weights"], d["lambdas"],
                                                       d["terms"], d["reward"], d["errors"])),
        ("compute_terminations", lambda: dk.compute_terminations(d["errors"], d["seq"], d["frame"], d["envelope"],
                                                                 d["ref"], d["diverged"], d["enabled"], d["mismatch"],
                                                                 d["done"], d["time_out"], d["criterion"])),
        ("scope_record", lambda: (dk.scope_record(d["seq"], d["frame"], d["criterion"], d["visits"], d["fails"]),
                                  dk.scope_record_rollouts(d["seq"], d["frame"], d["eplen"], d["done"], d["criterion"],
                                                           d["rollouts"]))),
        ("sample_start_frames", lambda: (dk.draw_uniforms(d["rng"], d["uniforms"]),
                                         dk.sample_start_frames(d["seq"], d["uniforms"], d["done"], d["cdf"],
                                                                d["ref"].length, d["frame"]))),
        ("build_observations", lambda: dk.build_observations(d["jq"], d["qd"], d["pact"], d["kp"], d["root_pose"],
                                                             d["root_vel"], d["obj_pose"], d["obj_vel"], d["vec"],
                                                             d["contact"], d["seq"], d["frame"], d["ref"], d["kmap"],
                                                             d["horizons"], d["obs"])),
    ]
    fns = [f for _, f in items]
    items.append(("all (one step)", lambda: [f() for f in fns]))
    items.append(("surface_vectors (keypoints only)", lambda: dk.surface_vectors(
        d["kp"], d["obj_index"], d["mesh_ids"], d["obj_pose"], d["obj_scale"], 0.5, d["vec_k"], d["dist_k"])))
    return items


def time_call(fn, device, replays):
    """Mean seconds per call: CUDA graph replays on CUDA, plain calls on CPU (after one warm-up)."""
    fn()
    wp.synchronize_device(device)
    if wp.get_device(device).is_cuda:
        with wp.ScopedCapture(device=device) as cap:
            fn()
        for _ in range(3):
            wp.capture_launch(cap.graph)
        wp.synchronize_device(device)
        t0 = time.perf_counter()
        for _ in range(replays):
            wp.capture_launch(cap.graph)
        wp.synchronize_device(device)
        return (time.perf_counter() - t0) / replays
    t0 = time.perf_counter()
    for _ in range(replays):
        fn()
    wp.synchronize_device(device)
    return (time.perf_counter() - t0) / replays


def torch_brute_force(d, meshes_tm, samples, device, chunk_rows):
    """Nearest-sample distance per (world, keypoint) with torch; returns (seconds, (N, K) numpy)."""
    import torch

    tdev = torch.device("cuda" if wp.get_device(device).is_cuda else "cpu")
    if tdev.type == "cuda":
        tdev = torch.device(str(wp.device_to_torch(device)))
    pts_tm = [torch.tensor(np.asarray(trimesh.sample.sample_surface(m, samples, seed=0)[0]), dtype=torch.float32,
                           device=tdev) for m in meshes_tm]
    kp = torch.tensor(d["points"].numpy(), device=tdev)
    pose = torch.tensor(d["obj_pose"].numpy(), device=tdev)
    scale = torch.tensor(d["obj_scale"].numpy(), device=tdev)
    index = torch.tensor(d["obj_index"].numpy(), device=tdev)

    def run():
        # world -> object frame, unscaled: R^T (p - t) / s, with R from the xyzw quaternion
        x, y, z, w = pose[:, 3], pose[:, 4], pose[:, 5], pose[:, 6]
        R = torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
                         2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                         2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1).view(-1, 3, 3)
        local = torch.einsum("nji,nkj->nki", R, kp - pose[:, None, :3]) / scale[:, None, None]
        out = torch.empty(kp.shape[:2], device=tdev)
        for m, P in enumerate(pts_tm):
            sel = (index == m).nonzero(as_tuple=True)[0]
            q = local[sel].reshape(-1, 3)
            res = torch.empty(q.shape[0], device=tdev)
            for i in range(0, q.shape[0], chunk_rows):
                res[i:i + chunk_rows] = torch.cdist(q[i:i + chunk_rows], P).min(1).values
            out[sel] = res.view(-1, kp.shape[1]) * scale[sel, None]
        return out

    run()
    sync = torch.cuda.synchronize if tdev.type == "cuda" else (lambda: None)
    sync()
    reps = 5 if tdev.type == "cuda" else 1
    t0 = time.perf_counter()
    for _ in range(reps):
        out = run()
    sync()
    return (time.perf_counter() - t0) / reps, out.cpu().numpy()


def exact_subset(d, meshes_tm, count, rng):
    """Exact distances (trimesh closest point) for ``count`` random (world, keypoint) pairs."""
    n = d["points"].shape[0]
    kp, pose, scale, index = d["points"].numpy(), d["obj_pose"].numpy(), d["obj_scale"].numpy(), d["obj_index"].numpy()
    picks = [(int(rng.integers(0, n)), int(rng.integers(0, P))) for _ in range(count)]
    exact = []
    for w, k in picks:
        local = Rotation.from_quat(pose[w, 3:]).inv().apply(kp[w, k] - pose[w, :3]) / scale[w]
        _, dist, _ = trimesh.proximity.closest_point(meshes_tm[index[w]], local[None])
        exact.append(dist[0] * scale[w])
    return picks, np.array(exact)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--worlds", type=int, nargs="+", default=[4096, 16384])
    ap.add_argument("--replays", type=int, default=200, help="graph replays (CUDA) or calls (CPU) per timing")
    ap.add_argument("--surface-samples", type=int, default=20000, help="torch brute force: samples per object")
    ap.add_argument("--oracle-subset", type=int, default=64, help="queries checked against the exact distance")
    ap.add_argument("--chunk-rows", type=int, default=8192, help="torch brute force: query rows per cdist call")
    ap.add_argument("--out", default=None, help="write results as JSON here")
    args = ap.parse_args(argv)
    wp.init()
    device = wp.get_device(args.device)
    rng = np.random.default_rng(0)
    meshes_tm = make_meshes()
    results = {"device": str(device), "device_name": device.name, "replays": args.replays, "runs": []}
    for n in args.worlds:
        d = build(n, device, meshes_tm, rng)
        run = {"worlds": n, "kernels_ms": {}}
        print(f"\n== {n} worlds on {device} ({device.name}); K={K} keypoints, B={B} bodies, P={P} D points, "
              f"obs_dim={d['obs'].shape[1]}")
        print(f"{'kernel':<34}{'ms/step':>10}{'us/world':>10}")
        for name, fn in step_items(d):
            t = time_call(fn, device, args.replays)
            run["kernels_ms"][name] = t * 1e3
            print(f"{name:<34}{t * 1e3:>10.4f}{t * 1e6 / n:>10.4f}")
        ms = run["kernels_ms"]
        run["d_every_body_extra_ms"] = ms["surface_vectors"] + ms["surface_points"] - ms["surface_vectors (keypoints only)"]
        print(f"D at {P} points instead of {K}: +{run['d_every_body_extra_ms']:.4f} ms/step")
        dk.surface_vectors(d["points"], d["obj_index"], d["mesh_ids"], d["obj_pose"], d["obj_scale"], 10.0, d["vec"],
                           d["dist"])
        t_warp = time_call(lambda: dk.surface_vectors(d["points"], d["obj_index"], d["mesh_ids"], d["obj_pose"],
                                                      d["obj_scale"], 10.0, d["vec"], d["dist"]), device, args.replays)
        warp_dist = d["dist"].numpy()
        t_torch, torch_dist = torch_brute_force(d, meshes_tm, args.surface_samples, device, args.chunk_rows)
        picks, exact = exact_subset(d, meshes_tm, args.oracle_subset, rng)
        err_w = max(abs(warp_dist[w, k] - e) for (w, k), e in zip(picks, exact))
        err_t = max(abs(torch_dist[w, k] - e) for (w, k), e in zip(picks, exact))
        run["surface_vs_torch"] = {"warp_bvh_ms": t_warp * 1e3, "torch_brute_force_ms": t_torch * 1e3,
                                   "speedup": t_torch / t_warp, "surface_samples": args.surface_samples,
                                   "warp_max_abs_err_m": float(err_w), "torch_max_abs_err_m": float(err_t),
                                   "oracle_queries": len(picks)}
        print(f"nearest surface: warp BVH {t_warp * 1e3:.4f} ms (max err {err_w:.2e} m) | torch brute force "
              f"{args.surface_samples} samples {t_torch * 1e3:.3f} ms (max err {err_t:.2e} m) | x{t_torch / t_warp:.1f}")
        results["runs"].append(run)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(results, fh, indent=2)
        print(f"wrote {args.out}")
    return results


if __name__ == "__main__":
    main()
