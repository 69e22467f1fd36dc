"""Palm alignment for MJCF hands: neutral-pose keypoints by MuJoCo forward
kinematics, then the Kabsch fit of :func:`dexplore.assets.hand_mano.fit_mano_wrist_to_root`.

How the built-in ``mano_wrist_to_root`` numbers were obtained: neutral pose = every
finger joint at 0 clamped into its range (Allegro thumb joint_12.0 -> 0.263), wrist
joints at 0 (root frame = world); the spec's keypoints (wrist + fingertips
[+ Allegro medial links]) were fitted by rotation + translation onto the MANO
template keypoints (FACTS 4.4 joints, fingertips extrapolated 0.8x along the last
bone) expressed in the MANO wrist frame. ``python -m dexplore.assets.hand_fit NAME``
prints the numbers stored in ``assets/hands/NAME/spec.toml``.
"""

from __future__ import annotations

import sys

import numpy as np

from dexplore.assets.hand_mano import fit_mano_wrist_to_root
from dexplore.assets.hand_errors import HandSpecError
from dexplore.assets.hand_spec import HandSpec


def neutral_keypoints_mjcf(spec: HandSpec, qpos_fingers: dict[str, float] | None = None) -> np.ndarray:
    """Keypoint positions in the root-body frame, (K, 3) float64 [m], spec order.

    ``qpos_fingers``: joint name -> value; unspecified joints sit at 0 clamped to range.
    """
    import mujoco

    if spec.model_format != "mjcf":
        raise HandSpecError(f"{spec.model_path}: neutral_keypoints_mjcf needs an MJCF model")
    m = mujoco.MjModel.from_xml_path(str(spec.model_path))
    d = mujoco.MjData(m)
    for j in range(m.njnt):
        lo, hi = m.jnt_range[j]
        v = (qpos_fingers or {}).get(m.joint(j).name, 0.0)
        d.qpos[m.jnt_qposadr[j]] = np.clip(v, lo, hi) if m.jnt_limited[j] else v
    mujoco.mj_kinematics(m, d)
    root = m.body(spec.root_body).id
    r_root, p_root = d.xmat[root].reshape(3, 3), d.xpos[root]
    pts = []
    for k in spec.keypoints:
        b = m.body(k.body).id
        world = d.xpos[b] + d.xmat[b].reshape(3, 3) @ np.asarray(k.offset)
        pts.append(r_root.T @ (world - p_root))
    return np.array(pts)


def fit_palm_alignment(spec: HandSpec) -> tuple[np.ndarray, float]:
    """(7,) root pose in the MANO wrist frame and the fit's RMS residual [m]."""
    pts = neutral_keypoints_mjcf(spec)
    return fit_mano_wrist_to_root(pts, [k.mano_index for k in spec.keypoints])


if __name__ == "__main__":
    from dexplore.assets.hand_spec_file import parse_hand_spec
    from dexplore.assets.hands import spec_file_of

    s = parse_hand_spec(spec_file_of(sys.argv[1]))
    pose, rms = fit_palm_alignment(s)
    print("mano_wrist_to_root = [" + ", ".join(f"{v:.6f}" for v in pose) + f"]  # rms {rms * 1000:.1f} mm")
