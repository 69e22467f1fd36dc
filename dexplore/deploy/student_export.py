"""Export a dexplore-distill run's vision student: one model file (`student_graph.StudentGraph`:
normalizers, PointNet++, prior, decoder, action post-processing) and a manifest of kind
"student" (the teacher's fields for the hand, control and goals, plus the student's
observation layout, camera, goal groups and latent)."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import torch

from .errors import DeployError
from .manifest import MANIFEST, MODEL_FILES
from .student_graph import STUDENT_INPUTS, StudentGraph

__all__ = ["export_student", "student_units"]

_UNITS = {"wrist_pos": "m, world (the palm root)", "wrist_rot": "6D rotation (two matrix columns), world",
          "joint_pos": "rad (finger joints, model order)", "prev_action": "[-1, 1] applied action",
          "onset": "0/1: the reference manipulates the object at the current frame",
          "cloud_empty": "0/1: no filled point slot",
          "keypoint_cloud": "m per robot keypoint (manifest hand.keypoints): the nearest filled cloud point minus "
                            "the keypoint, both in observation.points_frame (the keypoints, world, moved there "
                            "with the palm root's pose, as the cloud is)"}


def student_units(name: str) -> str:
    """Units of a student proprio block (``h{k}/`` prefixes stripped)."""
    return _UNITS[name.split("/", 1)[-1]]


def _camera(cam) -> dict:
    fx, fy, cx, cy = cam.intrinsics()
    return {"width": cam.width, "height": cam.height, "fx": fx, "fy": fy, "cx": cx, "cy": cy,
            "depth": "float metres along the optical axis (the camera's -Z), 0 = no return",
            "convention": "camera frame: looks along -Z, +Y up, +X right; pixel (row v, column u) has its centre "
                          "at (u + 0.5, v + 0.5); the pose is camera -> world, pos m + quat xyzw",
            "point_noise_m": cam.point_noise, "num_points": cam.num_points, "points_frame": cam.frame,
            "training_sim2real": {"depth_noise_m": cam.depth_noise, "pixel_dropout": cam.pixel_dropout,
                                  "pose_jitter_pos_m": cam.pose_jitter_pos, "pose_jitter_rot_rad": cam.pose_jitter_rot},
            "training_pose": {"radius_range_m": list(cam.radius_range),
                              "elevation_range_rad": list(cam.elevation_range),
                              "azimuth_range_rad": list(cam.azimuth_range), "look_at_m": list(cam.look_at)}}


def export_student(run: Path, fmt: str, out: Path | None) -> Path:
    """Export the student of the dexplore-distill run ``run`` (its folder or a checkpoint in it);
    see `export.export_run`."""
    from dexplore.assets import load_hand
    from dexplore.env.hand_points import observation_layout
    from dexplore.env.student_obs import GOAL_GROUPS, goal_columns
    from dexplore.learn.student_actor import _obs_config, load_student, resolve_student_run
    from dexplore.sim.builder import hand_only_layout

    import dexplore_kernels as dk

    from .export_files import build_manifest, check_out, write_folder, write_model

    run_dir, ckpt, cfg = resolve_student_run(run)
    out = Path(out) if out is not None else run_dir / f"export-{fmt}"
    check_out(out)
    hand = load_hand(cfg.env.hand)
    student, ck = load_student(ckpt, "cpu", hand=hand.name)
    obs_cfg = _obs_config(ck["config"]["student_obs"])
    dims = ck["dims"]
    if list(student.goal_names) != list(GOAL_GROUPS):
        raise DeployError(f"{ckpt}: goal groups {list(student.goal_names)}, expected {list(GOAL_GROUPS)}")
    layout = hand_only_layout(hand, cfg.sim)
    teacher_layout = observation_layout(hand, cfg.env.horizons)
    num_obs = teacher_layout[-1][1] + teacher_layout[-1][2]
    if dims["priv_dim"] != num_obs:
        raise DeployError(f"{ckpt}: distilled from a {dims['priv_dim']}-wide teacher observation, its task "
                          f"{run_dir / 'teacher_task.json'} makes {num_obs}")
    blocks = dk.student_layout(len(layout.finger_names), hand.num_actions, len(layout.keypoint_names),
                               obs_cfg.history)
    if blocks[-1][1] + blocks[-1][2] != student.proprio_dim:
        raise DeployError(f"{ckpt}: proprio is {student.proprio_dim} wide, the {hand.name} hand with history "
                          f"{obs_cfg.history} makes {blocks[-1][1] + blocks[-1][2]}")
    try:
        graph = StudentGraph(student, layout, cfg.env.action_smoothing, cfg.sim.wrist_pos_scale,
                             cfg.sim.wrist_rot_scale, cfg.sim.wrist_frame).eval()
    except ValueError as e:
        raise DeployError(f"{ckpt}: {e}") from None
    source = {"run": str(run_dir.resolve()), "checkpoint": str(Path(ckpt).resolve()),
              "iteration": ck.get("iteration")}
    m = build_manifest(cfg, hand, layout, num_obs, fmt, source)
    N, C, G = obs_cfg.camera.num_points, hand.num_actions, sum(student.goal_dims.values())
    cols = goal_columns(teacher_layout, cfg.env.horizons)
    m["kind"] = "student"
    m["io"] = {"inputs": {"proprio": [student.proprio_dim], "points": [N, 3], "point_mask": [N],
                          "goals": [G], "goal_mask": [len(GOAL_GROUPS)], "eps": [student.cfg.latent_dim],
                          "prev_applied": [C], "wrist_pose": [7]},
               "outputs": m["io"]["outputs"], "batch_axis": 0, "dtype": "float32"}
    m["teacher_observation"] = m.pop("observation")
    m["observation"] = {
        "version": dk.STUDENT_OBS_VERSION, "proprio_size": student.proprio_dim, "history": obs_cfg.history,
        "num_points": N,
        "points_frame": obs_cfg.camera.frame,
        "blocks": [{"name": n, "start": s, "size": k, "units": student_units(n)} for n, s, k in blocks],
        "goal_groups": [{"name": g, "size": student.goal_dims[g], "teacher_columns": cols[g]} for g in GOAL_GROUPS],
        "goal_units": "raw reference values as the teacher observation's goal blocks hold them (m and 6D "
                      "rotations, robot-root frame), horizon by horizon"}
    m["camera"] = _camera(obs_cfg.camera)
    m["latent"] = {"dim": student.cfg.latent_dim,
                   "eps": "model input: z = mu_p + exp(0.5 logvar_p) eps; the Controller draws eps ~ N(0, I) "
                          "once per episode and holds it (latent='sample'), or feeds zeros (latent='mean': the "
                          "prior mean)"}
    m["goals"]["groups"] = list(GOAL_GROUPS)
    m["student"] = {"config": asdict(student.cfg), "dims": dims}
    f32 = lambda *shape: torch.zeros(1, *shape)
    example = (f32(student.proprio_dim), torch.rand(1, N, 3) * 0.1, torch.ones(1, N), f32(G),
               torch.ones(1, len(GOAL_GROUPS)), f32(student.cfg.latent_dim), f32(C),
               torch.tensor([[0.0, 0.0, 0.3, 0, 0, 0, 1.0]]))

    def write(tmp: Path) -> None:
        write_model(graph, fmt, tmp / MODEL_FILES[fmt], example, inputs=STUDENT_INPUTS)
        (tmp / MANIFEST).write_text(json.dumps(m, indent=2))

    write_folder(out, write)
    return out
