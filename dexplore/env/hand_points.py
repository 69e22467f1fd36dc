"""What the env reads on the hand, from its `HandSpec` alone: the D query points, the contact
pairs of the mapping M, and the observation layout they make. No simulation is needed, so a
policy's input size can be checked against an env's before the env is built.

D (the paper's "vectors pointing from each hand joint to the nearest surface points of the
object") is queried at the spec's tracked keypoints first (`HandSpec.tracked_keypoints`) (the mapping M's robot indices then address
both the keypoints and D), then at the joint frame (body origin) of every contact body, palm
included, that no keypoint already marks with a zero offset.
"""

from __future__ import annotations

from dataclasses import dataclass

import dexplore_kernels as dk

from .config import EnvConfigError

__all__ = ["SurfacePoint", "surface_points", "contact_pairs", "keypoint_map", "observation_layout", "check_policy_inputs"]

REF_KEYPOINTS = 21
"""MANO keypoints of the reference."""


@dataclass(frozen=True)
class SurfacePoint:
    """One D query point: ``offset`` [m] in the frame of hand body ``body``."""

    name: str
    body: str
    offset: tuple[float, float, float]


def surface_points(hand) -> list[SurfacePoint]:
    """The D query points of ``hand``, in observation order (keypoints, then body joint frames)."""
    tracked = hand.tracked_keypoints  # the keypoints as the world reads them (wrist at the MANO wrist)
    points = [SurfacePoint(k.name, k.body, tuple(float(v) for v in k.offset)) for k in tracked]
    marked = {k.body for k in tracked if not any(k.offset)}
    points += [SurfacePoint(b, b, (0.0, 0.0, 0.0)) for b in hand.contact_bodies if b not in marked]
    return points


def contact_pairs(hand) -> list[tuple[int, int]]:
    """(contact-body column, MANO index) for every keypoint that sits on a contact body, the
    wrist (MANO 0) excepted: the pairs the contact term and criterion V compare."""
    col = {b: i for i, b in enumerate(hand.contact_bodies)}
    return [(col[k.body], k.mano_index) for k in hand.keypoints if k.body in col and k.mano_index != 0]


def keypoint_map(hand, device) -> dk.KeypointMap:
    """The mapping M on ``device``: every tracked keypoint against its MANO keypoint, and the
    contact pairs (`contact_pairs`); robot indices follow ``hand.tracked_keypoints``."""
    import numpy as np
    import warp as wp

    i32 = lambda x: wp.array(np.asarray(x, np.int32), dtype=wp.int32, device=device)
    pairs = contact_pairs(hand)
    kps = hand.tracked_keypoints
    kmap = dk.KeypointMap(robot=i32(np.arange(len(kps))), ref=i32([k.mano_index for k in kps]),
                          contact_robot=i32([p[0] for p in pairs]), contact_ref=i32([p[1] for p in pairs]),
                          wrist_align=tuple(float(x) for x in hand.mano_wrist_to_root[3:]))
    kmap.validate(len(kps), len(hand.contact_bodies), REF_KEYPOINTS)
    return kmap


def observation_layout(hand, horizons, task: str = "dexplore") -> list[tuple[str, int, int]]:
    """The env's observation layout for ``hand`` and goal ``horizons`` (`dexplore_kernels.observation_layout`);
    ``task="strict"`` appends the strict tracker's joint and root targets
    (`dexplore_kernels.strict_observation_layout`)."""
    k = len(hand.keypoints)
    layout = dk.observation_layout(hand.num_finger_dofs, hand.num_actions, k, len(hand.contact_bodies), k,
                                   len(contact_pairs(hand)), REF_KEYPOINTS, horizons,
                                   surface_point_count=len(surface_points(hand)))
    if task == "strict":
        layout += dk.strict_observation_layout(hand.num_finger_dofs, horizons, layout[-1][1] + layout[-1][2])
    return layout


def check_policy_inputs(source, num_obs: int, hand, horizons, task: str = "dexplore") -> None:
    """Raise `EnvConfigError` naming ``source`` (a checkpoint file) unless a policy of ``num_obs``
    inputs fits the env's observation row for ``hand``, ``horizons`` and ``task``."""
    layout = observation_layout(hand, horizons, task)
    want = layout[-1][1] + layout[-1][2]
    if int(num_obs) != want:
        d = next(size for name, _, size in layout if name == "surf_vec") // 3
        what = "strict-task env" if task == "strict" else "env"
        raise EnvConfigError(f"{source}: the policy takes {num_obs} observations, the {hand.name} {what} with horizons "
                             f"{tuple(horizons)} makes {want} (D at {d} points: {len(hand.keypoints)} keypoints and "
                             f"the hand bodies' joints); it was trained with another observation layout")
