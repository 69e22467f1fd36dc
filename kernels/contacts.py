"""Contacts C: binary contact flags per hand rigid body with its world's object.

Flags are float32 0.0 / 1.0 so they drop straight into observations and the reward. The source
is a MuJoCo(-Warp) style contact list: a live count, per contact slot the two geoms, the signed
distance and the world, plus the tables geom -> shape (per world) and shape -> body. Reference
contacts C_hat are thresholded D_hat distances, made once when the reference bank is built.
"""

from __future__ import annotations

import warp as wp

from .checks import check_array, common_device

wp.set_module_options({"enable_backward": False})

__all__ = ["contacts_from_mujoco"]


@wp.kernel
def _zero_2d_kernel(
    # outputs
    a: wp.array(dtype=float, ndim=2),
):
    """One thread = one entry of ``a``: set to 0."""
    i, j = wp.tid()
    a[i, j] = 0.0


@wp.kernel
def _mujoco_contacts_kernel(
    contact_count: wp.array(dtype=wp.int32),
    contact_geom: wp.array(dtype=wp.vec2i),
    contact_dist: wp.array(dtype=float),
    contact_world: wp.array(dtype=wp.int32),
    geom_to_shape: wp.array(dtype=wp.int32, ndim=2),
    shape_body: wp.array(dtype=wp.int32),
    body_world_start: wp.array(dtype=wp.int32),
    object_body: int,
    body_slot: wp.array(dtype=wp.int32),
    max_dist: float,
    # outputs
    contacts: wp.array(dtype=float, ndim=2),
):
    """One thread = one contact slot ``c``: if ``c < contact_count[0]``, its signed distance is at
    most ``max_dist`` [m] and it pairs world w's object (local body ``object_body``) with a local
    body of the same world that has a column ``body_slot[local] >= 0``, set
    ``contacts[w, column] = 1`` (every writer writes 1: no atomics needed)."""
    c = wp.tid()
    if c >= contact_count[0]:
        return
    if contact_dist[c] > max_dist:
        return
    w = contact_world[c]
    if w < 0 or w >= contacts.shape[0]:
        return
    g = contact_geom[c]
    if g[0] < 0 or g[1] < 0:
        return
    s0 = geom_to_shape[w, g[0]]
    s1 = geom_to_shape[w, g[1]]
    if s0 < 0 or s1 < 0:
        return
    b0 = shape_body[s0]
    b1 = shape_body[s1]
    if b0 < 0 or b1 < 0:
        return
    l0 = b0 - body_world_start[w]
    l1 = b1 - body_world_start[w]
    other = int(-1)
    if l0 == object_body:
        other = l1
    elif l1 == object_body:
        other = l0
    if other < 0 or other >= body_slot.shape[0]:
        return
    slot = body_slot[other]
    if slot >= 0:
        contacts[w, slot] = 1.0


def contacts_from_mujoco(
    contact_count: wp.array,
    contact_geom: wp.array,
    contact_dist: wp.array,
    contact_world: wp.array,
    geom_to_shape: wp.array,
    shape_body: wp.array,
    body_world_start: wp.array,
    object_body: int,
    body_slot: wp.array,
    max_dist: float,
    contacts: wp.array,
) -> None:
    """Hand-object contact flags from a MuJoCo-Warp contact list (two launches: clear, scatter).

    Args:
        contact_count: (1,) int32, number of live contact slots (``mjw_data.nacon``; read on the
            device: graph-safe).
        contact_geom: (C,) vec2i, the two MuJoCo geoms of each slot (``mjw_data.contact.geom``).
        contact_dist: (C,) float32 signed distance [m], negative = penetration.
        contact_world: (C,) int32 world of each slot.
        geom_to_shape: (N, G) int32, Newton shape of each MuJoCo geom per world (-1 = none;
            ``SolverMuJoCo.mjc_geom_to_newton_shape``).
        shape_body: (S,) int32 body of each shape, global numbering (-1 = static).
        body_world_start: (N,) int32 first body of each world.
        object_body: the object's body index within a world.
        body_slot: (Bw,) int32, output column of each local body (-1: not a contact body).
        max_dist: a slot counts as touching when its distance is at most this [m].
        contacts: output (N, B) float32 flags.
    """
    check_array("contact_geom", contact_geom, wp.vec2i, (None,))
    c = contact_geom.shape[0]
    check_array("contacts", contacts, wp.float32, (None, None))
    n = contacts.shape[0]
    dev = common_device(contact_count=contact_count, contact_geom=contact_geom, contact_dist=contact_dist,
                        contact_world=contact_world, geom_to_shape=geom_to_shape, shape_body=shape_body,
                        body_world_start=body_world_start, body_slot=body_slot, contacts=contacts)
    check_array("contact_count", contact_count, wp.int32, (1,))
    check_array("contact_dist", contact_dist, wp.float32, (c,))
    check_array("contact_world", contact_world, wp.int32, (c,))
    check_array("geom_to_shape", geom_to_shape, wp.int32, (n, None))
    check_array("shape_body", shape_body, wp.int32, (None,))
    check_array("body_world_start", body_world_start, wp.int32, (n,))
    check_array("body_slot", body_slot, wp.int32, (None,))
    if contacts.size == 0:
        return
    wp.launch(_zero_2d_kernel, dim=contacts.shape, device=dev, inputs=[], outputs=[contacts])
    if c > 0:
        wp.launch(_mujoco_contacts_kernel, dim=c, device=dev,
                  inputs=[contact_count, contact_geom, contact_dist, contact_world, geom_to_shape, shape_body,
                          body_world_start, int(object_body), body_slot, float(max_dist)],
                  outputs=[contacts])
