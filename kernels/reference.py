"""Containers for the reference (human MoCap) arrays and the keypoint mapping M.

Plain frozen dataclasses of ``wp.array``s, shared by the reward, termination, scope and
observation wrappers so each call does not take two dozen positional arrays. They hold no
state of their own; ``validate()`` checks shapes and dtypes once, at load time.
"""

from __future__ import annotations

from dataclasses import dataclass

import warp as wp

from .checks import KernelArgumentError, check_array

__all__ = ["ReferenceArrays", "KeypointMap"]


@dataclass(frozen=True)
class ReferenceArrays:
    """Per-(sequence, frame) reference data, padded to ``F_max`` frames; world frame, z-up.

    ``S`` sequences, ``F`` = F_max frames, ``Kh`` reference keypoints (21 for MANO).
    """

    keypoints: wp.array
    """Hand keypoints [m], shape (S, F, Kh), dtype vec3."""
    wrist_rot: wp.array
    """Wrist (MANO global) rotation, shape (S, F), dtype quat (xyzw)."""
    obj_pose: wp.array
    """Object pose (object frame -> world) [m, unit quat], shape (S, F), dtype transform."""
    surf_vec: wp.array
    """D_hat: keypoint -> nearest object surface point [m, world frame], shape (S, F, Kh), vec3."""
    surf_dist: wp.array
    """|D_hat| [m] (signed if precomputed signed), shape (S, F, Kh), float32."""
    contact: wp.array
    """C_hat flags 0/1, shape (S, F, Kh), float32."""
    manip: wp.array
    """1 where the frame is in the manipulation phase (contact criterion V active), (S, F) int32."""
    length: wp.array
    """Number of valid frames of each sequence (1..F), shape (S,), int32."""

    @property
    def shape(self) -> tuple[int, int, int]:
        """(S, F_max, Kh)."""
        return tuple(self.keypoints.shape)

    @property
    def device(self):
        return self.keypoints.device

    def validate(self) -> None:
        """Raise :class:`KernelArgumentError` unless every array matches ``keypoints``' (S, F, Kh)."""
        check_array("reference.keypoints", self.keypoints, wp.vec3, (None, None, None))
        s, f, k = self.keypoints.shape
        dev = self.keypoints.device
        check_array("reference.wrist_rot", self.wrist_rot, wp.quat, (s, f), dev)
        check_array("reference.obj_pose", self.obj_pose, wp.transform, (s, f), dev)
        check_array("reference.surf_vec", self.surf_vec, wp.vec3, (s, f, k), dev)
        check_array("reference.surf_dist", self.surf_dist, wp.float32, (s, f, k), dev)
        check_array("reference.contact", self.contact, wp.float32, (s, f, k), dev)
        check_array("reference.manip", self.manip, wp.int32, (s, f), dev)
        check_array("reference.length", self.length, wp.int32, (s,), dev)


@dataclass(frozen=True)
class KeypointMap:
    """The mapping M: pairs of robot and reference indices compared in rewards and observations."""

    robot: wp.array
    """Robot keypoint index of each mapped pair (into the (N, Kr) robot keypoints), (Mk,) int32."""
    ref: wp.array
    """Reference keypoint index of each mapped pair (into Kh), (Mk,) int32."""
    contact_robot: wp.array
    """Robot contact-body column of each contact pair (into the (N, B) flags), (Mc,) int32."""
    contact_ref: wp.array
    """Reference keypoint whose C_hat is compared with that body, (Mc,) int32."""
    wrist_align: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    """Fixed rotation (xyzw) from the MANO wrist frame to the robot root frame: the robot root
    should have rotation ``wrist_rot * wrist_align`` when it matches the reference."""

    @property
    def align_quat(self) -> wp.quat:
        return wp.quat(*[float(x) for x in self.wrist_align])

    def check_shapes(self) -> None:
        """Cheap check (no device read): int32 1-d index lists of matching lengths on one device."""
        check_array("map.robot", self.robot, wp.int32, (None,))
        check_array("map.ref", self.ref, wp.int32, (self.robot.shape[0],), self.robot.device)
        check_array("map.contact_robot", self.contact_robot, wp.int32, (None,), self.robot.device)
        check_array("map.contact_ref", self.contact_ref, wp.int32, (self.contact_robot.shape[0],), self.robot.device)

    def validate(self, robot_keypoints: int, contact_bodies: int, ref_keypoints: int) -> None:
        """Raise :class:`KernelArgumentError` unless the index lists fit the given counts (reads the
        indices back to the host: call once at load time, not per step)."""
        self.check_shapes()
        for name, arr, hi in (("map.robot", self.robot, robot_keypoints), ("map.ref", self.ref, ref_keypoints),
                              ("map.contact_robot", self.contact_robot, contact_bodies),
                              ("map.contact_ref", self.contact_ref, ref_keypoints)):
            vals = arr.numpy()
            if vals.size and (vals.min() < 0 or vals.max() >= hi):
                raise KernelArgumentError(f"{name}: indices must lie in [0, {hi}), got {vals.min()}..{vals.max()}")
        n = sum(x * x for x in self.wrist_align) ** 0.5
        if abs(n - 1.0) > 1e-4:
            raise KernelArgumentError(f"map.wrist_align: expected a unit quaternion, norm is {n}")
