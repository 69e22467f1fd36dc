"""MANO forward kinematics at ingest time, through the ``smplx`` package.

MANO model files are license-restricted and not bundled: the user registers at
https://mano.is.tue.mpg.de, downloads "Models & Code" and passes the folder holding
``MANO_RIGHT.pkl`` / ``MANO_LEFT.pkl`` as ``mano_model_dir``. ``smplx`` (``pip install
smplx``) is imported only here, only when a loader needs it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dexplore.data.reference import ReferenceError
from dexplore.data.rotations import axis_angle_to_quat

__all__ = ["MANO_TIP_VERTICES", "MANO_TO_21", "ManoUnavailableError", "mano_model_file", "mano_forward"]

MANO_TIP_VERTICES = {"right": (745, 317, 444, 556, 673), "left": (745, 317, 445, 556, 673)}
"""Fingertip vertices thumb, index, middle, ring, pinky (manopth's choice, FACTS.md 4.2)."""

MANO_TO_21 = (0, 13, 14, 15, 16, 1, 2, 3, 17, 4, 5, 6, 18, 10, 11, 12, 19, 7, 8, 9, 20)
"""21-point order from [16 MANO joints, 5 tips] (FACTS.md 4.3)."""


class ManoUnavailableError(ReferenceError):
    """MANO FK was needed but the model files (or smplx) are missing."""


def mano_model_file(mano_model_dir: str | Path | None, side: str, needed_for: str) -> Path:
    """The MANO pickle for ``side``, or a :class:`ManoUnavailableError` saying what to provide."""
    fname = f"MANO_{side.upper()}.pkl"
    hint = (
        f"{needed_for}: MANO forward kinematics needs the MANO model file {fname}. Register at "
        "https://mano.is.tue.mpg.de, download 'Models & Code' (mano_v1_2), and pass "
        "mano_model_dir=<the folder holding MANO_RIGHT.pkl and MANO_LEFT.pkl> (mano_v1_2/models). "
        "The files are license-restricted, so dexplore cannot bundle them."
    )
    if mano_model_dir is None:
        raise ManoUnavailableError(hint + " No mano_model_dir was given.")
    path = Path(mano_model_dir)
    path = path if path.is_file() else path / fname
    if not path.is_file():
        raise ManoUnavailableError(hint + f" Not found: {path}.")
    return path


def mano_forward(
    model_file: Path,
    side: str,
    global_orient: np.ndarray,
    hand_pose: np.ndarray,
    transl: np.ndarray | None = None,
    betas: np.ndarray | None = None,
    v_template: np.ndarray | None = None,
    num_pca_comps: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Run MANO (flat hand mean) on T frames.

    Args:
        model_file: ``MANO_RIGHT.pkl`` / ``MANO_LEFT.pkl``.
        global_orient: (T, 3) axis-angle [rad].
        hand_pose: (T, num_pca_comps) PCA coefficients, or (T, 45) axis-angle when
            ``num_pca_comps`` is None.
        transl: (T, 3) [m] or None; betas: (10,) or (T, 10) shape; v_template: (778, 3) [m]
            subject template (replaces the mean shape, as GRAB does).
    Returns:
        keypoints (T, 21, 3) [m] float64 in the 21-point order, joint rotations (T, 16, 4)
        xyzw (joint 0 global, others local; flat-hand mean added).
    """
    try:
        import smplx
        import torch
    except ImportError as exc:
        raise ManoUnavailableError(f"MANO forward kinematics needs the smplx package (pip install smplx): {exc}") from None
    t = int(np.asarray(global_orient).shape[0])
    use_pca = num_pca_comps is not None and num_pca_comps < 45
    kwargs = dict(is_rhand=(side == "right"), use_pca=use_pca, flat_hand_mean=True, batch_size=t)
    if use_pca:
        kwargs["num_pca_comps"] = int(num_pca_comps)
    if v_template is not None:
        kwargs["v_template"] = np.asarray(v_template, np.float32)
    model = smplx.MANO(str(model_file), **kwargs)

    def tens(a):
        return torch.from_numpy(np.array(a, np.float32))

    inputs = dict(global_orient=tens(global_orient), hand_pose=tens(hand_pose), return_full_pose=True)
    if transl is not None:
        inputs["transl"] = tens(transl)
    if betas is not None:
        b = np.asarray(betas, np.float32)
        inputs["betas"] = tens(np.broadcast_to(b, (t, b.shape[-1])))
    with torch.no_grad():
        out = model(**inputs)
    joints = out.joints[:, :16].double().numpy()
    tips = out.vertices[:, list(MANO_TIP_VERTICES[side])].double().numpy()
    keypoints = np.concatenate([joints, tips], axis=1)[:, list(MANO_TO_21)]
    full = out.full_pose.double().numpy().reshape(t, 16, 3)
    return keypoints, axis_angle_to_quat(full)
