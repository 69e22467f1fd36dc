"""The world's read-outs, refreshed after the substeps and after resets, and its divergence
guard: Newton/MuJoCo-Warp arrays handed to the `dexplore_kernels` wrappers (the kernels the
env and training run). None reads the host; every view and index table is made once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

import dexplore_kernels as dk

from .wrist_velocity import read_wrist_velocity


def _as(a: wp.array, dtype, shape) -> wp.array:
    """The same memory seen with another Warp dtype (e.g. (N, 7) float32 as (N,) transform)."""
    return wp.array(ptr=a.ptr, dtype=dtype, shape=shape, device=a.device, copy=False)


@dataclass
class Readout:
    """Typed views of a `HandObjectWorld`'s read-out buffers and the index tables the kernel
    wrappers take. Build with :meth:`of` after the world's buffers are allocated."""

    body_world_start: wp.array  # (N,) int32
    wrist_pose: wp.array  # (N, 1) transform view of world.wrist_pose
    root_body: wp.array  # (1,) int32 the root (palm) body within a world
    object_pose: wp.array
    object_vel: wp.array
    body_pose: wp.array  # (N, B) transform view of world.body_pose
    body_slot: wp.array  # (bodies per world,) int32 contact column of each local body, -1 if none

    @classmethod
    def of(cls, world) -> "Readout":
        L, n = world.layout, world.cfg.world_count
        slot = np.full(L.bodies_per_world, -1, np.int32)
        slot[L.contact_bodies] = np.arange(len(L.contact_bodies))
        return cls(body_world_start=world.model.body_world_start[:n],
                   wrist_pose=_as(world.wrist_pose, wp.transform, (n, 1)),
                   root_body=wp.array([L.root_body], dtype=wp.int32),
                   object_pose=_as(world.object_pose, wp.transform, (n,)),
                   object_vel=_as(world.object_vel, wp.spatial_vector, (n,)),
                   body_pose=_as(world.body_pose, wp.transform, (n, len(L.contact_bodies))),
                   body_slot=wp.array(slot, dtype=wp.int32))


def read_outs(world) -> None:
    """Refresh every read-out of ``world`` from its current state and last contact list."""
    m, L, cfg, s, r = world.model, world.layout, world.cfg, world.state, world._readout
    dk.body_poses(s.body_q, r.body_world_start, r.root_body, r.wrist_pose)
    # the palm twist from the wrist's joint rates (what the start cache keeps and resets restore)
    wp.launch(read_wrist_velocity, dim=cfg.world_count, inputs=[
        s.joint_q, s.joint_qd, L.coords_per_world, L.dofs_per_world, L.wrist_q, world._wrist_X_p],
        outputs=[world.wrist_vel])
    dk.world_bodies(s.body_q, s.body_qd, r.body_world_start, L.object_body, r.object_pose, r.object_vel)
    dk.gather_joints(s.joint_q, s.joint_qd, L.coords_per_world, L.dofs_per_world, world._finger_q, world.joint_q,
                     world.joint_qd)
    dk.keypoints_from_bodies(s.body_q, r.body_world_start, world._kp_body, world._kp_off, world.keypoints)
    dk.body_poses(s.body_q, r.body_world_start, world._cbodies, r.body_pose)
    d = world.solver.mjw_data
    dk.contacts_from_mujoco(d.nacon, d.contact.geom, d.contact.dist, d.contact.worldid,
                            world.solver.mjc_geom_to_newton_shape, m.shape_body, r.body_world_start, L.object_body,
                            r.body_slot, cfg.contact_dist, world.contacts)


def check_divergence(world) -> None:
    """Flag and park the worlds whose state blew up (`dexplore_kernels.check_divergence`); their
    articulations are masked for the caller's forward kinematics (``world._amask``)."""
    m, L, cfg, s = world.model, world.layout, world.cfg, world.state
    dk.check_divergence(s.joint_q, s.joint_qd, m.joint_q, L.coords_per_world, L.dofs_per_world, L.wrist_q + 3,
                        cfg.max_abs_q, cfg.max_abs_qd, world.diverged, world.solver.mjw_data.qacc_warmstart)
    dk.world_flags_to_mask(world.diverged, m.articulation_world, world._amask)
