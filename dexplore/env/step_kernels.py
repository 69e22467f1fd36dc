"""Warp kernels of the env's own step glue: frame bookkeeping, the start-state cache and
reset-state assembly. Everything per world and graph-capturable (no host reads)."""

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def advance_frame(seq: wp.array(dtype=wp.int32), length: wp.array(dtype=wp.int32),
                  # outputs
                  frame: wp.array(dtype=wp.int32), episode_len: wp.array(dtype=wp.int32)):
    """One thread = one world: its reference frame moves one control step forward (clamped
    to the sequence's last frame) and its episode length grows by one."""
    w = wp.tid()
    frame[w] = wp.min(frame[w] + 1, length[seq[w]] - 1)
    episode_len[w] = episode_len[w] + 1


@wp.kernel
def smooth_actions(raw: wp.array(dtype=float, ndim=2), prev: wp.array(dtype=float, ndim=2), alpha: float,
                   # outputs
                   applied: wp.array(dtype=float, ndim=2)):
    """One thread = (world, channel): the applied action is the exponential moving average
    alpha * policy action + (1 - alpha) * previous applied action; alpha >= 1 copies the policy's."""
    w, a = wp.tid()
    x = raw[w, a]
    if alpha < 1.0:
        x = alpha * x + (1.0 - alpha) * prev[w, a]
    applied[w, a] = x


@wp.kernel
def cache_good_states(
    done: wp.array(dtype=wp.int32), seq: wp.array(dtype=wp.int32), frame: wp.array(dtype=wp.int32),
    errors: wp.array(dtype=float, ndim=2), envelope: wp.array(dtype=float, ndim=3), fraction: float,
    bound: wp.array(dtype=float),
    wrist: wp.array(dtype=float, ndim=2), wrist_vel: wp.array(dtype=float, ndim=2), finger_q: wp.array(dtype=float, ndim=2),
    finger_qd: wp.array(dtype=float, ndim=2), obj: wp.array(dtype=float, ndim=2),
    obj_vel: wp.array(dtype=float, ndim=2), obj_scale: wp.array(dtype=float),
    scale_bin: wp.array(dtype=wp.int32), bins: int, applied: wp.array(dtype=float, ndim=2),
    # outputs
    claim: wp.array(dtype=wp.int32, ndim=2), valid: wp.array(dtype=wp.int32, ndim=2),
    c_scale: wp.array(dtype=float, ndim=2),
    c_wrist: wp.array(dtype=float, ndim=3), c_wristv: wp.array(dtype=float, ndim=3), c_fq: wp.array(dtype=float, ndim=3),
    c_fqd: wp.array(dtype=float, ndim=3), c_obj: wp.array(dtype=float, ndim=3), c_objv: wp.array(dtype=float, ndim=3),
    c_action: wp.array(dtype=float, ndim=3),
):
    """One thread = one world: if the world is alive and each error of criteria I-IV is below ``fraction`` of its
    envelope at its (sequence, frame) and below ``bound`` (4,), its state becomes that frame's
    cached start state for its object-scale bin: slot ``seq * bins + scale_bin[w]`` of the
    cache arrays (``S * bins`` rows), so worlds of every randomized scale keep starts of their
    own. It keeps the palm pose and twist (``wrist_vel``, the world's read-out), finger positions
    and rates, and the object pose and twist: a start from it moves as the rollout did. The first
    world to claim a slot in this step writes it (``claim`` is zeroed every step), so a slot
    never mixes two worlds' states. ``applied`` (N, A) is the action the step
    applied (after smoothing): the state of the action filter and the ``prev_action`` the policy
    observes next, so a start from the slot continues the filter where the rollout left it."""
    w = wp.tid()
    if done[w] != 0:
        return
    s = seq[w]
    f = frame[w]
    for c in range(4):
        if not (errors[w, c] < wp.min(fraction * envelope[s, f, c], bound[c])):
            return
    k = s * bins + scale_bin[w]
    if wp.atomic_add(claim, k, f, 1) != 0:
        return
    for i in range(7):
        c_wrist[k, f, i] = wrist[w, i]
        c_obj[k, f, i] = obj[w, i]
    for i in range(6):
        c_objv[k, f, i] = obj_vel[w, i]
        c_wristv[k, f, i] = wrist_vel[w, i]
    for j in range(finger_q.shape[1]):
        c_fq[k, f, j] = finger_q[w, j]
        c_fqd[k, f, j] = finger_qd[w, j]
    for a in range(applied.shape[1]):
        c_action[k, f, a] = applied[w, a]
    c_scale[k, f] = obj_scale[w]
    valid[k, f] = 1


@wp.kernel
def pick_sequences(mask: wp.array(dtype=wp.int32), uniforms: wp.array(dtype=float),
                   world_group: wp.array(dtype=wp.int32), group_start: wp.array(dtype=wp.int32),
                   group_count: wp.array(dtype=wp.int32), group_seqs: wp.array(dtype=wp.int32),
                   # outputs
                   seq: wp.array(dtype=wp.int32)):
    """One thread = one world: a masked world draws a new sequence among those of its object
    (a world's object is fixed when the model is built)."""
    w = wp.tid()
    if mask[w] == 0:
        return
    g = world_group[w]
    n = group_count[g]
    i = wp.min(int(uniforms[w] * float(n)), n - 1)
    seq[w] = group_seqs[group_start[g] + i]


@wp.func
def _cache_usable(use_cache: int, valid: wp.array(dtype=wp.int32, ndim=2), c_scale: wp.array(dtype=float, ndim=2),
                  k: int, f: int, scale: float) -> bool:
    """A cached state in slot k at frame f exists and was recorded with this world's object scale."""
    return use_cache != 0 and valid[k, f] != 0 and wp.abs(c_scale[k, f] - scale) <= 1.0e-5


@wp.kernel
def resolve_start_states(
    mask: wp.array(dtype=wp.int32), seq: wp.array(dtype=wp.int32), uniforms: wp.array(dtype=float),
    cache_probability: float, use_cache: int,
    startable: wp.array(dtype=wp.int32, ndim=2), valid: wp.array(dtype=wp.int32, ndim=2),
    ref_root: wp.array(dtype=float, ndim=3), ref_obj: wp.array(dtype=float, ndim=3),
    default_fq: wp.array(dtype=float), obj_scale: wp.array(dtype=float), rest_drop: wp.array(dtype=float),
    scale_bin: wp.array(dtype=wp.int32), bins: int, c_scale: wp.array(dtype=float, ndim=2),
    c_wrist: wp.array(dtype=float, ndim=3), c_wristv: wp.array(dtype=float, ndim=3), c_fq: wp.array(dtype=float, ndim=3),
    c_fqd: wp.array(dtype=float, ndim=3), c_obj: wp.array(dtype=float, ndim=3), c_objv: wp.array(dtype=float, ndim=3),
    c_action: wp.array(dtype=float, ndim=3),
    # outputs
    frame: wp.array(dtype=wp.int32), episode_len: wp.array(dtype=wp.int32),
    r_wrist: wp.array(dtype=float, ndim=2), r_wristv: wp.array(dtype=float, ndim=2), r_fq: wp.array(dtype=float, ndim=2),
    r_fqd: wp.array(dtype=float, ndim=2), r_obj: wp.array(dtype=float, ndim=2), r_objv: wp.array(dtype=float, ndim=2),
    from_cache: wp.array(dtype=wp.int32), start_frame: wp.array(dtype=wp.int32), r_action: wp.array(dtype=float, ndim=2),
):
    """One thread = one world: turn a masked world's sampled start frame into a start state.

    A world reads the cache slot of its object-scale bin (``seq * bins + scale_bin[w]``, as
    `cache_good_states` writes it); a cached state is usable only when it was recorded with the
    same (randomized) object scale as this world's. The frame moves back to the nearest frame that has a usable
    cached state or is an approach frame (frame 0 always is). A cached state is used with
    probability ``cache_probability`` (always when the frame is not an approach frame);
    otherwise the palm initialization (``from_cache[w]`` says which one it got; ``start_frame[w]``
    keeps the frame the episode starts at): root at the reference palm pose, fingers at
    ``default_fq``, the object at its reference pose lowered by ``rest_drop[w]`` (a scaled-down
    object rests lower), everything at rest. A cached start restores the slot's velocities too
    (palm twist ``r_wristv``, finger rates, object twist) and gets the slot's applied action in
    ``r_action`` (`after_reset` makes it the previous action); other starts leave it untouched.
    """
    w = wp.tid()
    if mask[w] == 0:
        return
    s = seq[w]
    f = frame[w]
    sc = obj_scale[w]
    k = s * bins + scale_bin[w]
    while f > 0 and startable[s, f] == 0 and not _cache_usable(use_cache, valid, c_scale, k, f, sc):
        f = f - 1
    cached = _cache_usable(use_cache, valid, c_scale, k, f, sc) and (startable[s, f] == 0 or uniforms[w] < cache_probability)
    frame[w] = f
    start_frame[w] = f
    episode_len[w] = 0
    from_cache[w] = wp.where(cached, 1, 0)
    if cached:
        for i in range(7):
            r_wrist[w, i] = c_wrist[k, f, i]
            r_obj[w, i] = c_obj[k, f, i]
        for i in range(6):
            r_objv[w, i] = c_objv[k, f, i]
            r_wristv[w, i] = c_wristv[k, f, i]
        for j in range(r_fq.shape[1]):
            r_fq[w, j] = c_fq[k, f, j]
            r_fqd[w, j] = c_fqd[k, f, j]
        for a in range(r_action.shape[1]):
            r_action[w, a] = c_action[k, f, a]
    else:
        for i in range(7):
            r_wrist[w, i] = ref_root[s, f, i]
            r_obj[w, i] = ref_obj[s, f, i]
        r_obj[w, 2] = ref_obj[s, f, 2] - rest_drop[w]
        for i in range(6):
            r_objv[w, i] = 0.0
            r_wristv[w, i] = 0.0
        for j in range(r_fq.shape[1]):
            r_fq[w, j] = default_fq[j]
            r_fqd[w, j] = 0.0


@wp.kernel
def after_reset(mask: wp.array(dtype=wp.int32), actions: wp.array(dtype=float, ndim=2),
                joint_qd: wp.array(dtype=float, ndim=2), from_cache: wp.array(dtype=wp.int32),
                cached_action: wp.array(dtype=float, ndim=2),
                # outputs
                prev_action: wp.array(dtype=float, ndim=2), prev_qd: wp.array(dtype=float, ndim=2)):
    """One thread = one world: a reset world's previous action is the action its cached state
    was recorded with (``from_cache``: the rollout's applied action, so the action filter and the
    observed previous action continue that rollout) or else the action that holds its new pose
    (``actions``); its previous joint velocity is the new one (no energy penalty for the jump)."""
    w = wp.tid()
    if mask[w] == 0:
        return
    for a in range(actions.shape[1]):
        prev_action[w, a] = wp.where(from_cache[w] != 0, cached_action[w, a], actions[w, a])
    for j in range(joint_qd.shape[1]):
        prev_qd[w, j] = joint_qd[w, j]


@wp.kernel
def add_inplace_2d(src: wp.array(dtype=float, ndim=2),
                   # outputs
                   dst: wp.array(dtype=float, ndim=2)):
    """One thread = one element: dst += src."""
    i, j = wp.tid()
    dst[i, j] = dst[i, j] + src[i, j]


@wp.kernel
def add_inplace_3d(src: wp.array(dtype=float, ndim=3),
                   # outputs
                   dst: wp.array(dtype=float, ndim=3)):
    """One thread = one element: dst += src."""
    i, j, k = wp.tid()
    dst[i, j, k] = dst[i, j, k] + src[i, j, k]


@wp.kernel
def reference_start_fingers(mask: wp.array(dtype=wp.int32), seq: wp.array(dtype=wp.int32),
                            frame: wp.array(dtype=wp.int32), ref_q: wp.array(dtype=float, ndim=3),
                            length: wp.array(dtype=wp.int32),
                            # outputs
                            start_fq: wp.array(dtype=float, ndim=2)):
    """One thread = one world: a reset world's start finger angles are the robot reference's at its
    start frame (the strict tracker's reference state initialization)."""
    w = wp.tid()
    if mask[w] == 0:
        return
    s = seq[w]
    f = wp.clamp(frame[w], 0, length[s] - 1)
    for j in range(start_fq.shape[1]):
        start_fq[w, j] = ref_q[s, f, j]
