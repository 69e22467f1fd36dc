"""Benchmark the deployed control step at batch 1, by part, for the state teacher and the vision
student (random weights of the paper's sizes; latency does not depend on the weights), with the
exported model on onnxruntime (CPU), TorchScript on the CPU and, when there is one, TorchScript
on a CUDA GPU.

Teacher (4 x 1024/1024/1024/512 ELU unless --run is given): input checks, the observation
assembly (Warp kernels on the CPU: D against the object mesh, the observation row), the model.
Student (the StudentConfig defaults: PointNet++ 128/32 centroids, 256-d feature, prior and
decoder 1024/512/256; a 64 x 64 depth image, 512 points, history 3): input checks, points (depth
image -> labelled points -> 512 by farthest-point sampling -> root frame, Warp kernels on the
CPU), the observation (proprio with history, goals), the model; and the model by part:
PointNet++ alone, prior + decoder + post-processing alone (each exported on its own).

    python experiments/bench_deploy.py --steps 300 --out bench_deploy.json
    python experiments/bench_deploy.py --what student --threads 2
    python experiments/bench_deploy.py --run runs/inspire-rse-seed0 --what teacher

Prints mean, median and 99th percentile [ms] per part and backend, and writes JSON with the
machine's CPU core count.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import tempfile
from pathlib import Path

import numpy as np
import warp as wp

wp.config.log_level = wp.LOG_WARNING

import torch  # noqa: E402

from dexplore.assets import load_hand  # noqa: E402
from dexplore.cli.errors import CliParser  # noqa: E402
from dexplore.data.corpus import load_run_corpus  # noqa: E402
from dexplore.deploy import Controller  # noqa: E402
from dexplore.deploy.export import export_run  # noqa: E402
from dexplore.deploy.sim_robot import SimulatedRobot  # noqa: E402
from dexplore.env.hand_points import observation_layout  # noqa: E402
from dexplore.learn.checkpoint import save_checkpoint, write_latest  # noqa: E402
from dexplore.learn.config import config_to_dict  # noqa: E402
from dexplore.learn.models import ActorCritic  # noqa: E402
from dexplore.learn.normalizer import EmpiricalNormalizer  # noqa: E402
from dexplore.learn.train_config import TrainConfig, config_to_json, load_preset  # noqa: E402

PARTS = ("check_s", "observe_s", "model_s", "total_s")
STUDENT_PARTS = ("check_s", "points_s", "observe_s", "model_s", "total_s")


def paper_run(run_dir: Path) -> TrainConfig:
    """A run folder holding a random teacher of the paper's size (latency does not depend on the
    weights), on the quickstart task."""
    cfg = load_preset("quickstart")
    cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, device="cpu"),
                              ppo=dataclasses.replace(cfg.ppo, actor_hidden_dims=(1024, 1024, 1024, 512),
                                                      critic_hidden_dims=(1024, 1024, 1024, 512)))
    hand = load_hand(cfg.env.hand)
    layout = observation_layout(hand, cfg.env.horizons)
    num_obs = layout[-1][1] + layout[-1][2]
    ac = ActorCritic(num_obs, hand.num_actions, cfg.ppo.actor_hidden_dims, cfg.ppo.critic_hidden_dims, cfg.ppo.activation)
    (run_dir / "checkpoints").mkdir(parents=True)
    (run_dir / "train_config.json").write_text(config_to_json(cfg))
    save_checkpoint(run_dir / "checkpoints" / "model_000000.pt", {
        "format_version": 1, "iteration": 0, "model": ac.state_dict(),
        "normalizer": EmpiricalNormalizer(num_obs).state_dict(),
        "config": {"ppo": config_to_dict(cfg.ppo), "runner": config_to_dict(cfg.runner)}})
    write_latest(run_dir / "checkpoints", "model_000000.pt")
    return cfg


def _stats(rows, parts) -> dict:
    ms = np.asarray(rows) * 1e3
    ms = np.concatenate([ms, ms.sum(1, keepdims=True)], 1)
    return {p: {"mean_ms": float(ms[:, j].mean()), "median_ms": float(np.median(ms[:, j])),
                "p99_ms": float(np.percentile(ms[:, j], 99))} for j, p in enumerate(parts)}


def time_controller(export_dir: Path, device: str, readings, goal, steps: int, warmup: int, threads: int,
                    student: dict | None = None) -> dict:
    """Step timings of a Controller on fixed readings; ``student``: the Controller's student
    options plus ``depth``, ``segmentation`` (a student export)."""
    student = dict(student or {})
    sensors = {k: student.pop(k) for k in ("depth", "segmentation") if k in student}
    ctl = Controller(export_dir, device=device, threads=threads, **student)
    joint_q, wrist, sensing = readings
    kw = dict(keypoints=sensing.keypoints, **sensors) if ctl.student is not None else dict(privileged=sensing)
    depth = kw.pop("depth", None)
    parts = STUDENT_PARTS if ctl.student is not None else PARTS
    dt = ctl.dt
    rows = []
    for i in range(warmup + steps):
        if ctl.finished or i == 0:
            k0 = i
            out = ctl.step(joint_q, wrist, depth, goal=goal, t=0.0, **kw)
        else:
            out = ctl.step(joint_q, wrist, depth, t=(i - k0) * dt, **kw)
        if i >= warmup:
            rows.append([out.timing[p] for p in parts[:-1]])
    r = _stats(rows, parts)
    if ctl.student is not None:
        r["_inputs"] = ctl.student.last_inputs
    return r


def paper_student_run(root: Path, teacher_cfg: TrainConfig) -> Path:
    """A dexplore-distill run folder in ``root`` holding a random student of the StudentConfig
    defaults for the teacher task ``teacher_cfg`` (the default camera: 64 x 64, 512 points)."""
    import dexplore_kernels as dk
    from dexplore.env.student_obs import goal_columns
    from dexplore.learn.dagger import STUDENT_KIND
    from dexplore.learn.distill_config import DistillConfig, distill_config_to_json
    from dexplore.learn.student import StudentPolicy
    from dexplore.sim.builder import hand_only_layout

    cfg = DistillConfig()
    hand = load_hand(teacher_cfg.env.hand)
    layout = hand_only_layout(hand, teacher_cfg.sim)
    obs_layout = observation_layout(hand, teacher_cfg.env.horizons)
    num_obs = obs_layout[-1][1] + obs_layout[-1][2]
    blocks = dk.student_layout(len(layout.finger_names), hand.num_actions, len(layout.keypoint_names),
                               cfg.student_obs.history)
    goal_dims = {g: len(c) for g, c in goal_columns(obs_layout, teacher_cfg.env.horizons).items()}
    dims = {"hand": hand.name, "observation_version": int(dk.STUDENT_OBS_VERSION),
            "proprio_dim": blocks[-1][1] + blocks[-1][2], "priv_dim": num_obs, "goal_dims": goal_dims,
            "action_dim": hand.num_actions, "num_points": cfg.student_obs.camera.num_points,
            "history": cfg.student_obs.history, "horizons": list(teacher_cfg.env.horizons)}
    student = StudentPolicy(cfg.student, dims["proprio_dim"], num_obs, goal_dims, hand.num_actions)
    (root / "checkpoints").mkdir(parents=True)
    (root / "distill_config.json").write_text(distill_config_to_json(cfg))
    (root / "teacher_task.json").write_text(config_to_json(teacher_cfg))
    save_checkpoint(root / "checkpoints" / "model_000000.pt", {
        "format_version": 1, "kind": STUDENT_KIND, "iteration": 0, "student": student.state_dict(),
        "student_spec": student.spec(), "dims": dims, "config": json.loads(distill_config_to_json(cfg))})
    write_latest(root / "checkpoints", "model_000000.pt")
    return root


def time_student_parts(export_dir: Path, fmt: str, device: str, inputs: dict, steps: int, warmup: int,
                       threads: int, sim_cfg) -> dict:
    """The student's model by part, each exported on its own: PointNet++ (points, mask -> feature)
    and the head (prior, latent, decoder, post-processing)."""
    import time

    from dexplore.deploy.export_files import write_model
    from dexplore.deploy.graph import OUTPUTS
    from dexplore.deploy.runtime import load_runtime
    from dexplore.deploy.student_graph import HeadPart, PointsPart, StudentGraph
    from dexplore.learn.student_actor import load_student
    from dexplore.sim.builder import hand_only_layout

    m = json.loads((export_dir / "manifest.json").read_text())
    student, _ = load_student(Path(m["source"]["checkpoint"]), "cpu")
    hand = load_hand(m["hand"]["spec"])
    c = m["control"]
    graph = StudentGraph(student, hand_only_layout(hand, sim_cfg), c["action_smoothing"], c["wrist_pos_scale_m"],
                         c["wrist_rot_scale_rad"], c["wrist_frame"]).eval()
    t = {k: torch.from_numpy(v) for k, v in inputs.items()}
    with torch.no_grad():
        feature = PointsPart(student)(t["points"], t["point_mask"])
    parts = {"pointnet": (PointsPart(student), ("points", "point_mask"), ("feature",),
                          (inputs["points"], inputs["point_mask"])),
             "prior_decoder": (HeadPart(graph), ("proprio", "feature", "goals", "goal_mask", "eps", "prev_applied",
                                                 "wrist_pose"), OUTPUTS,
                               (inputs["proprio"], feature.numpy(), inputs["goals"], inputs["goal_mask"],
                                inputs["eps"], inputs["prev_applied"], inputs["wrist_pose"]))}
    out = {}
    for name, (module, ins, outs, arrays) in parts.items():
        folder = export_dir.parent / f"part-{name}-{fmt}"
        folder.mkdir(exist_ok=True)
        path = folder / ("model.onnx" if fmt == "onnx" else "model.pt")
        write_model(module, fmt, path, tuple(torch.from_numpy(a) for a in arrays), inputs=ins, outputs=outs)
        rt = load_runtime(folder, {"format": fmt, "model_file": path.name, "io": {"inputs": dict.fromkeys(ins)}},
                          device, threads)
        rows = []
        for i in range(warmup + steps):
            t0 = time.perf_counter()
            rt.run(*arrays)
            if i >= warmup:
                rows.append([time.perf_counter() - t0])
        out[name] = _stats(rows, ("model_s", "total_s"))["model_s"]
    return out


def _print(title: str, results: list, parts) -> None:
    print(title)
    print(f"{'backend':<12} {'device':<7} " + " ".join(f"{p[:-2]:>22}" for p in parts))
    print(f"{'':<12} {'':<7} " + " ".join(f"{'mean / med / p99 ms':>22}" for _ in parts))
    for r in results:
        cells = " ".join(f"{r[p]['mean_ms']:6.2f} /{r[p]['median_ms']:6.2f} /{r[p]['p99_ms']:6.2f}" for p in parts)
        print(f"{r['backend']:<12} {r['device']:<7} {cells}")


def main(argv=None) -> int:
    from dexplore.learn.train_config import config_from_json
    from dexplore.sim.camera import CameraConfig

    p = CliParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--run", type=Path, default=None, help="a teacher run folder to export (default: a random paper-sized teacher)")
    p.add_argument("--what", choices=("teacher", "student", "both"), default="both")
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--warmup", type=int, default=20)
    p.add_argument("--backends", nargs="+", choices=("onnxruntime", "torchscript"), default=("onnxruntime", "torchscript"),
                   help="which runtimes to time (TorchScript also on cuda:0 when there is a GPU)")
    p.add_argument("--threads", type=int, default=0, help="onnxruntime intra-op threads (0: its default)")
    p.add_argument("--image", type=int, nargs=2, default=None, metavar=("H", "W"),
                   help="the student's depth image size [px] (default the manifest's, the training camera's; "
                        "576 640: the Femto Bolt's NFOV mode), same field of view")
    p.add_argument("--out", type=Path, default=None, help="JSON file of the results")
    a = p.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="bench_deploy."))
    run = a.run
    if run is None:
        run = tmp / "run"
        paper_run(run)
    cfg = config_from_json((run / "train_config.json").read_text())
    corpus = load_run_corpus(cfg.corpus, cfg.references)
    backends = [("onnxruntime", "onnx", "cpu"), ("torchscript", "torchscript", "cpu")]
    if torch.cuda.is_available():
        backends.append(("torchscript", "torchscript", "cuda:0"))
    backends = [b for b in backends if b[0] in a.backends]
    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    info = {"cpu_cores": os.cpu_count(), "cpu": platform.processor() or platform.machine(), "gpu": gpu,
            "torch_threads": torch.get_num_threads(), "onnxruntime_threads": a.threads or "default",
            "actor_hidden_dims": cfg.ppo.actor_hidden_dims if a.run is None else None, "steps": a.steps, "batch": 1}
    report = {"machine": info}
    head = f"{info['cpu_cores']} CPU cores ({info['cpu']}), GPU: {gpu or 'none'}; {a.steps} steps"
    if a.what in ("teacher", "both"):
        exports = {fmt: export_run(run, fmt, tmp / f"export-{fmt}") for fmt in sorted({b[1] for b in backends})}
        manifest = json.loads((exports["onnx"] / "manifest.json").read_text())
        ref = corpus.get(manifest["goals"]["sequences"][0]["name"])
        robot = SimulatedRobot(load_hand(cfg.env.hand), ref, cfg.sim)
        robot.reset()
        readings = robot.sense()
        results = []
        for name, fmt, device in backends:
            r = time_controller(exports[fmt], device, readings, ref.name, a.steps, a.warmup, a.threads)
            results.append({"backend": name, "device": device, **r})
        info["observation_size"] = manifest["observation"]["size"]
        report["results"] = results
        _print(f"teacher control step, batch 1, {head}", results, PARTS)
    if a.what in ("student", "both"):
        srun = paper_student_run(tmp / "student", cfg)
        exports = {fmt: export_run(srun, fmt, tmp / f"student-export-{fmt}") for fmt in sorted({b[1] for b in backends})}
        manifest = json.loads((exports["onnx"] / "manifest.json").read_text())
        ref = corpus.get(manifest["goals"]["sequences"][0]["name"])
        cam = dict(manifest["camera"])
        if a.image:
            cam["height"], cam["width"] = a.image
        cam_cfg = CameraConfig(width=cam["width"], height=cam["height"], num_points=cam["num_points"])
        robot = SimulatedRobot(load_hand(cfg.env.hand), ref, cfg.sim, camera=cam_cfg)
        robot.reset()
        readings = robot.sense()
        depth, seg = robot.sense_depth()
        opts = {"camera_pose": robot.camera_pose(), "depth": depth, "segmentation": seg,
                "intrinsics": cam_cfg.intrinsics(), "image_size": (cam["height"], cam["width"])}
        results = []
        for name, fmt, device in backends:
            r = time_controller(exports[fmt], device, readings, ref.name, a.steps, a.warmup, a.threads, opts)
            inputs = r.pop("_inputs")
            r["model_parts"] = time_student_parts(exports[fmt], fmt, device, inputs, a.steps, a.warmup, a.threads,
                                                    cfg.sim)
            results.append({"backend": name, "device": device, **r})
        info["student"] = {"config": manifest["student"]["config"], "proprio_size": manifest["observation"]["proprio_size"],
                           "image": [cam["height"], cam["width"]], "num_points": cam["num_points"],
                           "visible_pixels": int((seg > 0).sum())}
        report["student_results"] = results
        _print(f"student control step, batch 1, {head}; {cam['height']} x {cam['width']} depth, "
               f"{int((seg > 0).sum())} object/hand pixels, {cam['num_points']} points", results, STUDENT_PARTS)
        print("student model by part (each exported alone), mean / med / p99 ms:")
        for r in results:
            cells = "  ".join(f"{k} {v['mean_ms']:6.2f} /{v['median_ms']:6.2f} /{v['p99_ms']:6.2f}"
                              for k, v in r["model_parts"].items())
            print(f"{r['backend']:<12} {r['device']:<7} {cells}")
    if a.out:
        a.out.write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
