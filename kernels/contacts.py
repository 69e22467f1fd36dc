"""Contacts C: binary contact flags per hand rigid body with the object (and C_hat for references).

Flags are float32 0.0 / 1.0 so they drop straight into observations and the reward.
Three sources:

- a per-body force matrix the sim already fills (e.g. ``SensorContact.force_matrix`` reshaped to
  ``(N, B)`` vec3, or force magnitudes ``(N, B)`` float): :func:`contacts_from_force`;
- the raw rigid-contact list (``rigid_contact_count``, ``rigid_contact_shape0/1`` and the solver's
  ``contact_f`` observable): :func:`contacts_from_list` sums the contact force magnitudes per
  (world, hand body) with atomics, then thresholds the sum;
- distances (reference keypoints' D_hat distances -> C_hat): :func:`contacts_from_distance`.
"""

from __future__ import annotations

import warp as wp

from .checks import KernelArgumentError, check_array, common_device

wp.set_module_options({"enable_backward": False})

__all__ = ["contacts_from_force", "contacts_from_list", "contacts_from_distance"]


@wp.kernel
def _flags_from_force_vec_kernel(
    force: wp.array(dtype=wp.vec3, ndim=2),
    threshold: float,
    # outputs
    contact: wp.array(dtype=float, ndim=2),
):
    """One thread = (world, hand body): ``contact = 1`` iff ``|force| > threshold`` [N]."""
    w, b = wp.tid()
    contact[w, b] = wp.where(wp.length(force[w, b]) > threshold, 1.0, 0.0)


@wp.kernel
def _flags_from_force_mag_kernel(
    force: wp.array(dtype=float, ndim=2),
    threshold: float,
    # outputs
    contact: wp.array(dtype=float, ndim=2),
):
    """One thread = (world, hand body): ``contact = 1`` iff ``force > threshold`` [N]."""
    w, b = wp.tid()
    contact[w, b] = wp.where(force[w, b] > threshold, 1.0, 0.0)


@wp.kernel
def _zero_2d_kernel(
    # outputs
    a: wp.array(dtype=float, ndim=2),
):
    """One thread = one entry of ``a``: set to 0."""
    i, j = wp.tid()
    a[i, j] = 0.0


@wp.func
def _hand_slot_touching(b_hand: int, b_other: int, body_hand_slot: wp.array(dtype=wp.int32),
                        body_world: wp.array(dtype=wp.int32), object_body: wp.array(dtype=wp.int32)):
    # (world, slot) of b_hand if it is a hand body and b_other is that world's object, else (-1, -1)
    if b_hand < 0 or b_other < 0:
        return -1, -1
    slot = body_hand_slot[b_hand]
    if slot < 0:
        return -1, -1
    w = body_world[b_hand]
    if w < 0 or w >= object_body.shape[0]:
        return -1, -1
    if object_body[w] != b_other:
        return -1, -1
    return w, slot


@wp.kernel
def _scatter_contact_force_kernel(
    contact_count: wp.array(dtype=wp.int32),
    contact_shape0: wp.array(dtype=wp.int32),
    contact_shape1: wp.array(dtype=wp.int32),
    contact_force: wp.array(dtype=wp.spatial_vector),
    shape_body: wp.array(dtype=wp.int32),
    body_world: wp.array(dtype=wp.int32),
    body_hand_slot: wp.array(dtype=wp.int32),
    object_body: wp.array(dtype=wp.int32),
    # outputs
    body_force: wp.array(dtype=float, ndim=2),
):
    """One thread = one contact slot ``c`` (< ``contact_count[0]``): if the contact pairs a hand body
    with its world's object (either order), atomically adds ``|linear part of contact_force[c]|`` [N]
    to ``body_force[world, hand slot]``."""
    c = wp.tid()
    if c >= contact_count[0]:
        return
    s0 = contact_shape0[c]
    s1 = contact_shape1[c]
    if s0 < 0 or s1 < 0:
        return
    b0 = shape_body[s0]
    b1 = shape_body[s1]
    f = contact_force[c]
    mag = wp.length(wp.vec3(f[0], f[1], f[2]))
    w, slot = _hand_slot_touching(b0, b1, body_hand_slot, body_world, object_body)
    if slot < 0:
        w, slot = _hand_slot_touching(b1, b0, body_hand_slot, body_world, object_body)
    if slot >= 0:
        wp.atomic_add(body_force, w, slot, mag)


@wp.kernel
def _flags_from_distance_kernel(
    dist: wp.array(dtype=float, ndim=2),
    threshold: float,
    # outputs
    contact: wp.array(dtype=float, ndim=2),
):
    """One thread = (row, point): ``contact = 1`` iff ``dist < threshold`` [m] (signed distances
    inside the object count as contact)."""
    i, j = wp.tid()
    contact[i, j] = wp.where(dist[i, j] < threshold, 1.0, 0.0)


def contacts_from_force(force: wp.array, threshold: float, contact: wp.array) -> None:
    """Contact flags from a per-body force matrix.

    Args:
        force: (N, B) vec3 force on each hand body from the object [N], or (N, B) float32 magnitudes.
        threshold: force above which a body counts as touching [N].
        contact: output (N, B) float32, 1.0 touching / 0.0 not.
    """
    if not isinstance(force, wp.array) or force.ndim != 2:
        raise KernelArgumentError("force: expected a 2-d wp.array (N, B)")
    dev = common_device(force=force, contact=contact)
    check_array("contact", contact, wp.float32, force.shape)
    if force.dtype == wp.vec3:
        kernel = _flags_from_force_vec_kernel
    elif force.dtype == wp.float32:
        kernel = _flags_from_force_mag_kernel
    else:
        raise KernelArgumentError("force: expected dtype vec3 or float32")
    wp.launch(kernel, dim=force.shape, device=dev, inputs=[force, float(threshold)], outputs=[contact])


def contacts_from_list(
    contact_count: wp.array,
    contact_shape0: wp.array,
    contact_shape1: wp.array,
    contact_force: wp.array,
    shape_body: wp.array,
    body_world: wp.array,
    body_hand_slot: wp.array,
    object_body: wp.array,
    threshold: float,
    body_force: wp.array,
    contact: wp.array,
) -> None:
    """Contact flags from the raw rigid-contact list (three launches: clear, scatter, threshold).

    Args:
        contact_count: (1,) int32, number of valid contacts (read on the device: graph-safe).
        contact_shape0, contact_shape1: (C,) int32, the two shapes of each contact slot (-1 = none).
        contact_force: (C,) spatial_vector, force of each contact, linear part (first 3) [N].
        shape_body: (S,) int32, body of each shape (-1 = static).
        body_world: (Btot,) int32, world of each body (-1 = global).
        body_hand_slot: (Btot,) int32, column in the output for hand bodies, -1 for every other body.
        object_body: (N,) int32, the object's body index (global numbering) in each world.
        threshold: summed force magnitude above which a hand body counts as touching [N].
        body_force: output (N, B) float32, summed contact force magnitudes with the object [N].
        contact: output (N, B) float32 flags.
    """
    check_array("contact_shape0", contact_shape0, wp.int32, (None,))
    c = contact_shape0.shape[0]
    check_array("body_force", body_force, wp.float32, (None, None))
    n, b = body_force.shape
    dev = common_device(contact_count=contact_count, contact_shape0=contact_shape0, contact_shape1=contact_shape1,
                        contact_force=contact_force, shape_body=shape_body, body_world=body_world,
                        body_hand_slot=body_hand_slot, object_body=object_body, body_force=body_force,
                        contact=contact)
    check_array("contact_count", contact_count, wp.int32, (1,))
    check_array("contact_shape1", contact_shape1, wp.int32, (c,))
    check_array("contact_force", contact_force, wp.spatial_vector, (c,))
    check_array("shape_body", shape_body, wp.int32, (None,))
    check_array("body_world", body_world, wp.int32, (None,))
    check_array("body_hand_slot", body_hand_slot, wp.int32, (body_world.shape[0],))
    check_array("object_body", object_body, wp.int32, (n,))
    check_array("contact", contact, wp.float32, (n, b))
    wp.launch(_zero_2d_kernel, dim=(n, b), device=dev, inputs=[], outputs=[body_force])
    if c > 0:
        wp.launch(_scatter_contact_force_kernel, dim=c, device=dev,
                  inputs=[contact_count, contact_shape0, contact_shape1, contact_force, shape_body, body_world,
                          body_hand_slot, object_body],
                  outputs=[body_force])
    wp.launch(_flags_from_force_mag_kernel, dim=(n, b), device=dev, inputs=[body_force, float(threshold)],
              outputs=[contact])


def contacts_from_distance(dist: wp.array, threshold: float, contact: wp.array) -> None:
    """Contact flags from surface distances (C_hat of reference keypoints from their D_hat).

    Args:
        dist: (A, K) float32 distances [m] (e.g. a reference ``(S, F, K)`` array reshaped to
            ``(S*F, K)``).
        threshold: distance below which a point counts as in contact [m].
        contact: output (A, K) float32 flags.
    """
    check_array("dist", dist, wp.float32, (None, None))
    dev = common_device(dist=dist, contact=contact)
    check_array("contact", contact, wp.float32, dist.shape)
    wp.launch(_flags_from_distance_kernel, dim=dist.shape, device=dev, inputs=[dist, float(threshold)],
              outputs=[contact])
