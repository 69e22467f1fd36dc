"""Per-world domain randomization of the object (paper table): sampling and material maps.

All draws come from one `numpy.random.default_rng(cfg.seed)`, in a fixed order, so a seed
reproduces every world's values. Shape scale is fixed at build (Newton freezes shape scale
at finalize); friction, restitution and density can be re-drawn later for chosen worlds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import SimConfig


@dataclass
class Randomization:
    """Sampled per-world factors, float64 arrays of shape (N,) (all 1 when randomize=False)."""

    friction_scale: np.ndarray
    restitution_scale: np.ndarray
    density_scale: np.ndarray
    shape_scale: np.ndarray
    """Linear object scale, already snapped to `cfg.shape_scale_bins` bin centres."""
    shape_bin: np.ndarray
    """(N,) int: index of the shape-scale bin of each world."""


def scale_bin_centres(cfg: SimConfig) -> np.ndarray:
    """(bins,) float64: centres of `cfg.shape_scale_bins` equal bins over `cfg.shape_scale`."""
    lo, hi = cfg.shape_scale
    edges = np.linspace(lo, hi, cfg.shape_scale_bins + 1)
    return 0.5 * (edges[:-1] + edges[1:])


def sample_randomization(cfg: SimConfig, rng: np.random.Generator) -> Randomization:
    """Draw every world's factors: friction, restitution, density (each (N,)), then shape."""
    n = cfg.world_count
    if not cfg.randomize:
        ones = np.ones(n)
        return Randomization(ones, ones.copy(), ones.copy(), ones.copy(), np.zeros(n, dtype=np.int64))
    friction, restitution, density = sample_material(cfg, rng, n)
    lo, hi = cfg.shape_scale
    raw = rng.uniform(lo, hi, size=n)
    bins = cfg.shape_scale_bins
    shape_bin = np.minimum(((raw - lo) / max(hi - lo, 1e-12) * bins).astype(np.int64), bins - 1)
    return Randomization(friction, restitution, density, scale_bin_centres(cfg)[shape_bin], shape_bin)


def group_shape_bins(rnd: Randomization, object_index: np.ndarray) -> Randomization:
    """Sort the shape-scale draws within each run of consecutive worlds with the same object.

    Worlds of one object and one scale bin then sit next to each other, so the builder merges
    them with a few batched `replicate` calls instead of one per world (4096 worlds: ~8 calls,
    not ~3600). Each run keeps its multiset of scales, so the distribution is unchanged and a
    seed still reproduces every world's values."""
    object_index = np.asarray(object_index)
    shape_bin, shape_scale = rnd.shape_bin.copy(), rnd.shape_scale.copy()
    n, start = len(object_index), 0
    while start < n:
        stop = start + 1
        while stop < n and object_index[stop] == object_index[start]:
            stop += 1
        order = start + np.argsort(shape_bin[start:stop], kind="stable")
        shape_bin[start:stop], shape_scale[start:stop] = shape_bin[order], shape_scale[order]
        start = stop
    return Randomization(rnd.friction_scale, rnd.restitution_scale, rnd.density_scale, shape_scale, shape_bin)


def material_ranges(cfg: SimConfig, level: float = 1.0) -> tuple[tuple[float, float], ...]:
    """The (friction, restitution, density) scale ranges at an automatic-domain-randomization
    ``level`` in [0, 1]: each range shrinks linearly toward the nominal scale 1, from the config's
    range at level 1 to the single value 1 at level 0 (where ADR starts)."""
    if not 0.0 <= level <= 1.0:
        raise ValueError(f"ADR level must be in [0, 1], got {level}")
    return tuple((1.0 + level * (lo - 1.0), 1.0 + level * (hi - 1.0))
                 for lo, hi in (cfg.friction_scale, cfg.restitution_scale, cfg.density_scale))


def sample_material(cfg: SimConfig, rng: np.random.Generator, count: int, level: float = 1.0):
    """(friction, restitution, density) scales, each float64 (count,), from the config ranges
    (narrowed to ``level``, see `material_ranges`)."""
    return tuple(rng.uniform(lo, hi, size=count) for lo, hi in material_ranges(cfg, level))


def restitution_to_damping_ratio(e: np.ndarray, floor: float) -> np.ndarray:
    """Damping ratio zeta of a linear spring-damper contact whose bounce keeps the fraction e
    of the approach speed: e = exp(-pi zeta / sqrt(1 - zeta^2)), solved for zeta."""
    e = np.clip(np.asarray(e, dtype=np.float64), 1e-6, 1.0 - 1e-6)
    ln = np.log(e)
    return np.maximum(-ln / np.sqrt(np.pi**2 + ln**2), floor)


def restitution_solref(timeconst: float, dampratio: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo solref (timeconst', dampratio) whose contact spring has the stiffness of the
    critically damped default (timeconst, 1) but the damping ratio `dampratio`.

    MuJoCo's positive solref sets damping b = 2 / (dmax timeconst) and stiffness
    k = d / (dmax^2 timeconst^2 dampratio^2): lowering dampratio alone stiffens the spring
    (k ~ 1 / zeta^2), which at our physics dt is unstable (a 2 mm drop bounced 15 cm).
    Keeping k and lowering b needs timeconst' = timeconst / dampratio."""
    z = np.asarray(dampratio, dtype=np.float64)
    return timeconst / z, z


def solref_to_ke_kd(timeconst: np.ndarray, dampratio: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Newton shape (ke, kd) that Newton's `convert_solref` turns into MuJoCo solref
    (timeconst, dampratio): timeconst = 2 / kd, dampratio = kd / 2 * sqrt(1 / ke)."""
    tc = np.asarray(timeconst, dtype=np.float64)
    z = np.asarray(dampratio, dtype=np.float64)
    return 1.0 / (tc**2 * z**2), 2.0 / tc


def sample_drive_scales(cfg: SimConfig) -> tuple[np.ndarray, np.ndarray]:
    """(PD-gain scale, effort-limit scale), each float64 (N,), of the hand in every world
    (`SimConfig.pd_gain_scale`, `effort_limit_scale`), from a stream of their own seeded by
    ``cfg.seed``: ones, without drawing, when both ranges are (1, 1)."""
    n = cfg.world_count
    if tuple(cfg.pd_gain_scale) == (1.0, 1.0) and tuple(cfg.effort_limit_scale) == (1.0, 1.0):
        return np.ones(n), np.ones(n)
    rng = np.random.default_rng([cfg.seed, 0xD51])
    return rng.uniform(*cfg.pd_gain_scale, size=n), rng.uniform(*cfg.effort_limit_scale, size=n)


def scale_hand_drives(ke: np.ndarray, kd: np.ndarray, effort: np.ndarray, hand_dofs: np.ndarray, dofs_per_world: int,
                      gain_scale: np.ndarray, effort_scale: np.ndarray) -> None:
    """Scale in place the per-DOF gains ``ke``, ``kd`` and limits ``effort`` (world-major, all
    worlds) of the DOFs ``hand_dofs`` (local to a world) of world w by ``gain_scale[w]`` and
    ``effort_scale[w]``."""
    idx = (np.arange(len(gain_scale))[:, None] * dofs_per_world + np.asarray(hand_dofs)[None]).ravel()
    g = np.repeat(gain_scale, len(hand_dofs))
    ke[idx] *= g
    kd[idx] *= g
    effort[idx] *= np.repeat(effort_scale, len(hand_dofs))
