"""dexplore.deploy.Controller: a Newton world driven only through it at 30 Hz tracks a
reference end to end, seeing what the env shows the policy and commanding the env's targets;
finite-difference rates; inputs of the wrong shape, unit, range or rate are refused."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from deploy_helpers import eval_env, make_run

from dexplore.assets import load_hand
from dexplore.deploy import Controller, DeployError, TeacherSensing
from dexplore.deploy.export import export_run
from dexplore.deploy.sim_robot import SimulatedRobot
from dexplore.learn.policy_file import load_policy


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    root = tmp_path_factory.mktemp("ctl")
    # a gentle random policy: a saturating one drives the palm into the table at 2 cm per step
    cfg = make_run(root / "run", gain=3.0)
    return cfg, root / "run", export_run(root / "run", "onnx", root / "export")


def test_simulated_robot_runs_a_reference_through_the_controller(exported):
    cfg, run, out = exported
    env, corpus = eval_env(cfg, [0])
    full = corpus[0]
    # the first 30 frames (a second at 30 Hz) as a reference of its own: the goal blocks of the
    # lock-step's frames (horizons up to 8 ahead) are the full sequence's
    ref = full.replace(name=full.name + "-head", **{k: getattr(full, k)[:30] for k in (
        "keypoints", "joint_rotations", "object_pos", "object_quat")})
    policy, _ = load_policy(run / "checkpoints" / "model_000001.pt", "cpu")
    robot = SimulatedRobot(load_hand(cfg.env.hand), ref, cfg.sim)
    robot.reset()
    ctl = Controller(out)
    targets_view = env.world.torch_views()["targets"]
    obs = env._t_obs
    # the two worlds get targets equal to float rounding; contacts make the rest (a resting object's
    # velocity of ~1e-3 rad/s) drift apart by that much, so the lock-step runs a few steps
    lockstep = 5
    steps = 0
    while not ctl.finished:
        joint_q, wrist, sensing = robot.sense()
        goal = ref if steps == 0 else None
        tg = ctl.step(joint_q, wrist, goal=goal, t=robot.t, privileged=sensing)
        if steps < lockstep:
            diff = np.abs(ctl.last_observation - obs.numpy())
            assert diff.max() < 5e-3 and np.mean(diff < 1e-4) > 0.99, (steps, diff.max(), int(diff.argmax()))
            obs, *_ = env.step(policy(obs))
            # the same state at the start: the same targets; later the drift above moves them a little
            np.testing.assert_allclose(tg.finger_q, targets_view[0, 6:].numpy(), atol=1e-5 if steps == 0 else 2e-3)
        robot.command(tg)
        steps += 1
    assert steps == ref.num_frames - 1 and ctl.frame == ref.num_frames - 1
    assert int(robot.world.diverged.numpy()[0]) == 0
    # the actuators are the actuated joints' targets
    slots = ctl.manifest["hand"]["actuated_slots"]
    np.testing.assert_array_equal(tg.actuators, tg.finger_q[slots])


def _readings(robot):
    joint_q, wrist, s = robot.sense(velocities=False)
    return joint_q, wrist, s


def test_rates_from_finite_differences_and_refusals(exported):
    cfg, run, out = exported
    env, corpus = eval_env(cfg, [0])
    del env
    ref = corpus[0]
    robot = SimulatedRobot(load_hand(cfg.env.hand), ref, cfg.sim)
    robot.reset()
    ctl = Controller(out)
    blocks = {b["name"]: (b["start"], b["size"]) for b in ctl.manifest["observation"]["blocks"]}
    q0, w0, s0 = _readings(robot)
    with pytest.raises(DeployError, match="goal: the first step"):
        ctl.step(q0, w0, t=0.0, privileged=s0)
    with pytest.raises(DeployError, match="not a reference of this export"):
        ctl.step(q0, w0, goal="no-such-seq", t=0.0, privileged=s0)
    tg = ctl.step(q0, w0, goal=ref.name, t=0.0, privileged=s0)
    robot.command(tg)
    q1, w1, s1 = _readings(robot)
    bad = {
        "shape": dict(joint_q=q1[:-1]),
        "radians expected": dict(joint_q=np.degrees(q1) + 30.0),
        "quaternion norm": dict(wrist_pose=np.r_[w1[:3], 2 * w1[3:]]),
        "metres expected": dict(wrist_pose=np.r_[w1[:3] * 1000.0, w1[3:]]),
        "from the palm": dict(privileged=dataclasses.replace(s1, keypoints=s1.keypoints * 1000.0)),
        "must be 0 or 1": dict(privileged=dataclasses.replace(s1, contacts=s1.contacts + 0.5)),
        "NaN": dict(privileged=dataclasses.replace(s1, object_pose=np.full(7, np.nan))),
        "not a depth image": dict(depth=np.zeros((4, 4))),
        "needs TeacherSensing": dict(privileged=None),
        "runs at 30.0 Hz": dict(t=0.1),
    }
    good = dict(joint_q=q1, wrist_pose=w1, t=robot.t, privileged=s1)
    for match, change in bad.items():
        with pytest.raises(DeployError, match=match):
            ctl.step(**{**good, **change})
        assert ctl.frame == 1  # a refused step changes nothing
    ctl.step(**good)
    o = ctl.last_observation[0]
    s, n = blocks["joint_vel"]
    np.testing.assert_allclose(o[s:s + n], (q1 - q0) / robot.dt, rtol=1e-4, atol=1e-4)
    s, _ = blocks["root_lin_vel"]
    from scipy.spatial.transform import Rotation as R

    lin = R.from_quat(w1[3:]).inv().apply((w1[:3] - w0[:3]) / robot.dt)  # root frame
    np.testing.assert_allclose(o[s:s + 3], lin, rtol=1e-4, atol=1e-4)
    s, _ = blocks["prev_action"]
    np.testing.assert_allclose(o[s:s + 12], tg.applied, atol=1e-6)
