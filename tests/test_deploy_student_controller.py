"""dexplore.deploy.Controller with a vision student: a Newton world with a depth camera driven
only through it at 30 Hz (depth image -> points -> observation -> action) sees what the env's
student observation shows in lock-step and acts as the torch student; history, latent and goal
options; depth images of the wrong shape, unit or dtype and other bad inputs are refused."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from deploy_helpers import eval_env, make_student_run

from dexplore.assets import load_hand
from dexplore.deploy import Controller, DeployError
from dexplore.deploy.export import export_run
from dexplore.deploy.sim_robot import SimulatedRobot
from dexplore.env.student_obs import GOAL_GROUPS, StudentObservation
from dexplore.learn.checkpoint import latest_checkpoint
from dexplore.learn.student_actor import _obs_config, load_student


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    root = tmp_path_factory.mktemp("student-ctl")
    cfg, run = make_student_run(root)
    student, ck = load_student(latest_checkpoint(run / "checkpoints"), "cpu")
    obs_cfg = _obs_config(ck["config"]["student_obs"])
    # one fixed camera pose for the env and the robot, and no point noise: their clouds can match
    cam = dataclasses.replace(obs_cfg.camera, radius_range=(0.6, 0.6), elevation_range=(0.9, 0.9),
                              azimuth_range=(0.4, 0.4), point_noise=0.0)
    return cfg, export_run(run, "onnx", root / "export"), student, dataclasses.replace(obs_cfg, camera=cam)


def _act(student, x):
    t = {k: torch.from_numpy(v) for k, v in x.items()}
    sizes = [student.goal_dims[g] for g in GOAL_GROUPS]
    goals = dict(zip(GOAL_GROUPS, torch.split(t["goals"], sizes, 1)))
    with torch.no_grad():
        return student.act(t["proprio"], t["points"], t["point_mask"] > 0.5, goals, t["goal_mask"] > 0.5,
                           t["eps"]).clamp(-1.0, 1.0).numpy()[0]


def test_simulated_robot_with_a_camera_runs_the_student_through_the_controller(exported):
    cfg, out, student, obs_cfg = exported
    env, corpus = eval_env(cfg, [0])
    ref = corpus[0]
    sobs = StudentObservation(env, obs_cfg, goals=GOAL_GROUPS, seed=0)
    sobs.reset()
    robot = SimulatedRobot(load_hand(cfg.env.hand), ref, cfg.sim, camera=obs_cfg.camera)
    robot.reset()
    np.testing.assert_allclose(robot.camera_pose(), sobs.camera.cam_pose.numpy()[0], atol=1e-6)
    ctl = Controller(out, camera_pose=robot.camera_pose(), goals="all", seed=3)
    blocks = {b["name"]: (b["start"], b["size"]) for b in ctl.manifest["observation"]["blocks"]}
    kc, kn = blocks["keypoint_cloud"]
    slot = blocks["h1/wrist_pos"][0]
    eps0, prev, prev_applied = None, None, None
    for i in range(6):
        joint_q, wrist, sensing = robot.sense()
        depth, seg = robot.sense_depth()
        assert seg.max() == 2 and (seg == 0).any()  # hand, object and table in view
        tg = ctl.step(joint_q, wrist, depth, goal=ref.name if i == 0 else None, t=robot.t,
                      keypoints=sensing.keypoints, segmentation=seg)
        x = ctl.student.last_inputs
        # depth -> points in the controller = the robot camera's own cloud (same kernels, from labels)
        n = int(robot.camera.valid_count.numpy()[0])
        assert n > 10 and x["point_mask"][0].sum() == n
        np.testing.assert_allclose(x["points"][0, :n], robot.camera.points.numpy()[0, :n], atol=1e-5)
        # the model file acts as the torch student on the controller's inputs
        np.testing.assert_allclose(tg.action, _act(student, x), atol=1e-5)
        if i < 3:  # lock-step with the env (same start state; contacts drift the worlds apart later)
            p_env = sobs.proprio.numpy()[0]
            head = np.r_[0:kc]
            diff = np.abs(x["proprio"][0, head] - p_env[head])
            assert diff.max() < 5e-3 and np.mean(diff < 1e-4) > 0.95, (i, diff.max(), int(diff.argmax()))
            np.testing.assert_allclose(x["goals"][0], torch.cat([sobs.goals[g] for g in GOAL_GROUPS], 1)[0],
                                       atol=2e-3)
            if i == 0:
                np.testing.assert_allclose(x["points"][0], sobs.points.numpy()[0], atol=1e-4)
                np.testing.assert_allclose(x["proprio"][0, kc:kc + kn], p_env[kc:kc + kn], atol=1e-4)
            with torch.no_grad():
                a = student.act(sobs.proprio, sobs.points, sobs.point_mask, sobs.goals, sobs.goal_mask,
                                torch.from_numpy(x["eps"])).clamp(-1.0, 1.0)
            env.step(a)
            sobs.update(env.no_worlds)
        if i == 0:
            eps0 = x["eps"].copy()
            assert np.abs(eps0).max() > 0  # drawn
            np.testing.assert_array_equal(x["proprio"][0, :slot], x["proprio"][0, slot:2 * slot])  # history = now
        else:
            np.testing.assert_array_equal(x["eps"], eps0)  # held for the episode
            np.testing.assert_array_equal(x["proprio"][0, slot:2 * slot], prev[:slot])  # h1 = last step's h0
        s, k = blocks["prev_action"]
        np.testing.assert_array_equal(x["proprio"][0, s:s + k], x["prev_applied"][0])
        if i:
            np.testing.assert_array_equal(x["prev_applied"][0], prev_applied)  # the filter's state is kept
        prev, prev_applied = x["proprio"][0].copy(), tg.applied.astype(np.float32)
        robot.command(tg)
    assert int(robot.world.diverged.numpy()[0]) == 0 and ctl.frame == 6
    np.testing.assert_array_equal(tg.actuators, tg.finger_q[ctl.manifest["hand"]["actuated_slots"]])
    # a new episode draws a new eps; the prior mean feeds zeros
    joint_q, wrist, sensing = robot.sense()
    depth, seg = robot.sense_depth()
    ctl.step(joint_q, wrist, depth, goal=ref.name, t=robot.t, keypoints=sensing.keypoints, segmentation=seg)
    assert np.abs(ctl.student.last_inputs["eps"] - eps0).max() > 1e-3 and ctl.frame == 1
    mean = Controller(out, camera_pose=robot.camera_pose(), goals="wrist", latent="mean")
    mean.step(joint_q, wrist, depth, goal=ref.name, t=robot.t, keypoints=sensing.keypoints, segmentation=seg)
    x = mean.student.last_inputs
    assert not x["eps"].any() and x["goal_mask"].tolist() == [[1.0, 0.0, 0.0]]
    # no segmentation: the table (z <= 5 mm) is dropped, the rest kept
    crop = Controller(out, camera_pose=robot.camera_pose())
    crop.step(joint_q, wrist, depth, goal=ref.name, t=robot.t, keypoints=sensing.keypoints)
    pts, lab = crop._observer.cloud_world()
    assert (lab > 0).sum() > 10 and pts[lab > 0, 2].min() > 0.005


def test_student_inputs_are_refused_when_wrong(exported):
    cfg, out, student, obs_cfg = exported
    _, corpus = eval_env(cfg, [0])
    ref = corpus[0]
    robot = SimulatedRobot(load_hand(cfg.env.hand), ref, cfg.sim, camera=obs_cfg.camera)
    robot.reset()
    q0, w0, s0 = robot.sense()
    d0, seg0 = robot.sense_depth()
    with pytest.raises(DeployError, match="camera_pose: a vision student needs"):
        Controller(out).step(q0, w0, d0, goal=ref.name, t=0.0, keypoints=s0.keypoints)
    for kwargs, match in ((dict(latent="random"), "latent:"), (dict(goals="elbow"), "unknown goal group"),
                          (dict(intrinsics=(10.0, 10.0, 12.0, 12.0)), "give both"),
                          (dict(camera_pose=np.r_[robot.camera_pose()[:3] * 1000, robot.camera_pose()[3:]]),
                           "metres expected")):
        with pytest.raises(DeployError, match=match):
            Controller(out, **{"camera_pose": robot.camera_pose(), **kwargs})
    ctl = Controller(out, camera_pose=robot.camera_pose())
    tg = ctl.step(q0, w0, d0, goal=ref.name, t=0.0, keypoints=s0.keypoints, segmentation=seg0)
    robot.command(tg)
    q1, w1, s1 = robot.sense()
    d1, seg1 = robot.sense_depth()
    nan = d1.copy()
    nan[3, 4] = np.nan
    bad = {
        "integer image": dict(depth=(d1 * 1000).astype(np.uint16)),
        "exceeds 10.0 m: metres expected": dict(depth=d1 * 1000.0),
        r"depth: shape \(23, 24\)": dict(depth=d1[:-1]),
        "NaN or Inf": dict(depth=nan),
        "negative value": dict(depth=d1 - 1.0),
        "depth: a vision student needs": dict(depth=None),
        "segmentation: shape": dict(segmentation=seg1[:, :-1]),
        "0 drop": dict(segmentation=seg1 + 3),
        "from the palm": dict(keypoints=s1.keypoints * 1000.0),
        "keypoints: a vision student needs": dict(keypoints=None),
        "privileged: a vision student": dict(privileged=s1),
        "radians expected": dict(joint_q=np.degrees(q1) + 30.0),
        "runs at 30.0 Hz": dict(t=0.1),
    }
    good = dict(joint_q=q1, wrist_pose=w1, depth=d1, t=robot.t, keypoints=s1.keypoints, segmentation=seg1)
    for match, change in bad.items():
        with pytest.raises(DeployError, match=match):
            ctl.step(**{**good, **change})
        assert ctl.frame == 1  # a refused step changes nothing
    ctl.step(**good)
    assert ctl.frame == 2
    # another camera image: its intrinsics and size are given, and the manifest's size is refused
    big = Controller(out, camera_pose=robot.camera_pose(), intrinsics=(20.0, 20.0, 24.0, 24.0), image_size=(48, 48))
    with pytest.raises(DeployError, match=r"expected \(48, 48\)"):
        big.step(q0, w0, d0, goal=ref.name, t=0.0, keypoints=s0.keypoints)
    big.step(q0, w0, np.kron(d0, np.ones((2, 2), np.float32)), goal=ref.name, t=0.0, keypoints=s0.keypoints,
             segmentation=np.kron(seg0, np.ones((2, 2), np.int32)))
