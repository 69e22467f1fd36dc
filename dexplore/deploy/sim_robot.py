"""A simulated robot for the control loop: one Newton world of the hand and a reference's
object, read like a robot's sensors and driven only by a `Controller`'s targets (PD targets
of the palm pose and finger joints), at the control rate. It starts where an evaluation
rollout starts (palm at the reference's first frame, fingers at their rest, object at its
reference pose, randomization off), so the loop is tested without hardware. With a camera
(`dexplore.sim.camera.CameraConfig`) it also renders the depth image a vision student's
controller takes, and the per-pixel object / hand segmentation."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .controller import Targets, TeacherSensing

__all__ = ["SimulatedRobot"]


class SimulatedRobot:
    """``hand`` a HandSpec, ``reference`` the sequence whose object and start it takes,
    ``sim_cfg`` the run's SimConfig (world count, device and randomization are set here);
    ``camera`` a CameraConfig for a depth camera (its pose drawn from its ranges with
    ``camera_seed``), None for none."""

    def __init__(self, hand, reference, sim_cfg, object_asset=None, camera=None, camera_seed: int = 0):
        import warp as wp

        from dexplore.assets.objects import load_object
        from dexplore.env.reference_bank import build_reference_bank
        from dexplore.sim import HandObjectWorld

        obj = object_asset or load_object(reference.object_id)
        cfg = replace(sim_cfg, world_count=1, device="cpu", randomize=False)
        self.world = HandObjectWorld.build(hand, [obj], np.zeros(1, np.int64), cfg)
        self.dt = cfg.control_dt
        with wp.ScopedDevice("cpu"):
            mesh = wp.Mesh(points=wp.array(np.asarray(obj.mesh.vertices, np.float32), dtype=wp.vec3),
                           indices=wp.array(np.asarray(obj.mesh.faces, np.int32).ravel(), dtype=wp.int32))
            # the reference at the control rate, palm-aligned (only its first frame is read here)
            bank = build_reference_bank([reference], [reference.object_id], [mesh], hand, 1.0 / self.dt, 0.015, 0.5,
                                        "cpu")
        self._start_wrist = bank.root_pose[0, 0].astype(np.float32)
        self._start_obj = bank.obj_pose[0, 0].astype(np.float32)
        L = self.world.layout
        self._rest_fq = np.clip(0.0, L.finger_lower, L.finger_upper).astype(np.float32)
        self.steps = 0
        self.camera = None
        if camera is not None:
            from dexplore.sim.camera import WorldCamera

            self.camera = WorldCamera(self.world, camera, seed=camera_seed)

    @property
    def t(self) -> float:
        """Simulated time [s] since the reset."""
        return self.steps * self.dt

    def reset(self) -> None:
        w = self.world
        w.reset(np.ones(1, np.int32), self._start_wrist[None], self._rest_fq[None], self._start_obj[None])
        self.steps = 0

    def sense(self, velocities: bool = True) -> tuple[np.ndarray, np.ndarray, TeacherSensing]:
        """(joint_q (J,), wrist_pose (7,), TeacherSensing) of the current state; with
        ``velocities``, the simulator's rates too (else the controller differentiates)."""
        w = self.world
        rates = dict(joint_qd=w.joint_qd.numpy()[0], wrist_vel=w.wrist_vel.numpy()[0],
                     object_vel=w.object_vel.numpy()[0]) if velocities else {}
        s = TeacherSensing(object_pose=w.object_pose.numpy()[0], keypoints=w.keypoints.numpy()[0],
                           body_pose=w.body_pose.numpy()[0], contacts=w.contacts.numpy()[0], **rates)
        return w.joint_q.numpy()[0].copy(), w.wrist_pose.numpy()[0].copy(), s

    def camera_pose(self) -> np.ndarray:
        """(7,) the camera's pose, camera -> world [m, quat xyzw]."""
        return self.camera.cam_pose.numpy()[0].copy()

    def sense_depth(self) -> tuple[np.ndarray, np.ndarray]:
        """Render the camera: (depth (H, W) float32 [m] along the optical axis, 0 = no return;
        segmentation (H, W) int32: 0 table / background, 1 object, 2 hand)."""
        c = self.camera
        c.capture()
        shape = c.shape_index.numpy()[0].astype(np.int64)
        labels = c.shape_label.numpy()
        seg = np.where((shape >= 0) & (shape < len(labels)), labels[np.clip(shape, 0, len(labels) - 1)], 0)
        return c.depth.numpy()[0].copy(), seg.astype(np.int32)

    def command(self, targets: Targets) -> None:
        """Apply the targets for one control step."""
        self.world.step_targets(np.asarray(targets.wrist_pose, np.float32)[None],
                                np.asarray(targets.finger_q, np.float32)[None])
        self.steps += 1
