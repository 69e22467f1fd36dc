"""Built-in hand registry and bring-your-own hands.

``load_hand("inspire")`` / ``load_hand("allegro")`` read the bundled spec files
``assets/hands/<name>/spec.toml``; ``load_hand("path/to/spec.toml")`` (or ``.yaml``)
loads a user's hand (schema in :mod:`dexplore.assets.hand_spec_file`).
"""

from __future__ import annotations

from pathlib import Path

from dexplore.assets.hand_model_file import read_model_info
from dexplore.assets.hand_errors import HandSpecError
from dexplore.assets.hand_spec import HandSpec
from dexplore.assets.hand_spec_file import load_hand_spec
from dexplore_assets import ROOT as _ASSET_ROOT

HANDS_DIR = _ASSET_ROOT / "hands"
"""Folder of the bundled hands, one sub-folder with a ``spec.toml`` per hand."""


def hand_names() -> list[str]:
    """Names of the bundled hands (sorted)."""
    return sorted(p.parent.name for p in HANDS_DIR.glob("*/spec.toml"))


def spec_file_of(name: str) -> Path:
    """Spec file of a bundled hand; raises HandSpecError for an unknown name."""
    path = HANDS_DIR / name / "spec.toml"
    if not path.is_file():
        raise HandSpecError(f"unknown hand {name!r}: not a bundled hand {hand_names()} nor a spec file path")
    return path


def load_hand(name_or_spec_path: str | Path) -> HandSpec:
    """A validated HandSpec for a bundled hand name or a spec file path."""
    s = str(name_or_spec_path)
    if isinstance(name_or_spec_path, str) and s in hand_names():
        return load_hand_spec(spec_file_of(s))
    path = Path(name_or_spec_path)
    if path.suffix.lower() in (".toml", ".yaml", ".yml") or path.exists():
        return load_hand_spec(path)
    return load_hand_spec(spec_file_of(s))


def hand_mass(spec: HandSpec) -> float | None:
    """Total hand mass [kg]: compiled by MuJoCo for MJCF, summed from the file otherwise."""
    if spec.model_format == "mjcf":
        import mujoco

        try:
            return float(mujoco.MjModel.from_xml_path(str(spec.model_path)).body_mass.sum())
        except ValueError as e:  # MuJoCo's compiler: "XML Error: ..." / "Error: ..." over several lines
            problem = " ".join(str(e).split())
            raise HandSpecError(f"{spec.spec_path or spec.model_path}: MuJoCo cannot compile {spec.model_path.name}: "
                                f"{problem}") from None
    return read_model_info(spec.model_path, spec.model_format).mass


def hand_summary(spec: HandSpec) -> dict:
    """One row of the hands table: counts, names and mass."""
    return {
        "name": spec.name,
        "side": spec.side,
        "model": spec.model_path.name,
        "format": spec.model_format,
        "dofs": spec.num_dofs,
        "finger_dofs": spec.num_finger_dofs,
        "actuated": spec.num_actuated,
        "mimic": spec.num_mimic,
        "actions": spec.num_actions,
        "keypoints": len(spec.keypoints),
        "keypoint_mano_indices": [k.mano_index for k in spec.keypoints],
        "fingertips": len(spec.fingertips),
        "contact_bodies": len(spec.contact_bodies),
        "mass_kg": hand_mass(spec),
        "finger_gains": spec.finger_gains,
        "wrist_gains": spec.wrist_gains,
    }
