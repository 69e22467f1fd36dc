"""Peak contact and constraint counts of a rollout, measured on the device after every physics
substep, and the MuJoCo Warp buffer sizes (`SimConfig.nconmax`, `njmax`) chosen from them.

MuJoCo Warp keeps one contact pool of ``nconmax * world_count`` contacts shared by all worlds
(``naconmax``) and ``njmax`` constraint rows per world. Its counters are raw demand: a step that
wants more contacts or rows than allocated still counts them (and drops the excess), so a peak
above the allocation means the rollout overflowed.

A measurement file (JSON, written by ``experiments/measure_capacity.py``) holds at least
``worlds``, ``peak_contacts_total`` and ``peak_constraints_per_world``; :func:`sizes_from_peaks`
turns it into buffer sizes.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco_warp
import warp as wp


@wp.kernel(enable_backward=False)
def count_world_contacts(nacon: wp.array[int], contact_world: wp.array[int], counts: wp.array[int]):
    """One thread = one slot of the contact pool (dim naconmax): count the stored contacts of each world."""
    i = wp.tid()
    if i < nacon[0]:
        wp.atomic_add(counts, contact_world[i], 1)


@wp.kernel(enable_backward=False)
def fold_peaks(counts: wp.array[int], nefc: wp.array[int], nacon: wp.array[int], ncollision: wp.array[int],
               peak_contacts: wp.array[int], peak_constraints: wp.array[int], peak_totals: wp.array[int]):
    """One thread = one world: keep the running maxima of its contact count and constraint
    rows, clear its contact count; world 0 also keeps the pool's total contacts and the
    broad phase's candidate pairs (``peak_totals`` [0] and [1])."""
    w = wp.tid()
    peak_contacts[w] = wp.max(peak_contacts[w], counts[w])
    peak_constraints[w] = wp.max(peak_constraints[w], nefc[w])
    counts[w] = 0
    if w == 0:
        peak_totals[0] = wp.max(peak_totals[0], nacon[0])
        peak_totals[1] = wp.max(peak_totals[1], ncollision[0])


_O = mujoco_warp.OverflowType
CAPACITY_OVERFLOWS = int(_O.NEFC | _O.NJMAX_NNZ | _O.BROADPHASE | _O.NARROWPHASE | _O.CCD | _O.HFIELD | _O.EPA_HORIZON)
"""The bits of MuJoCo Warp's per-world ``Data.overflow`` (`mujoco_warp.OverflowType`) that mean a
buffer was too small and something was dropped: NEFC (constraint rows beyond ``njmax``),
NJMAX_NNZ, BROADPHASE and NARROWPHASE (the contact pool shared by all worlds: set in every world),
CCD, HFIELD and EPA_HORIZON. The iteration limits (ITERATIONS, LS_ITERATIONS) are left out: they
bind by design during contact-rich exploration."""


@wp.kernel(enable_backward=False)
def fold_overflow(overflow: wp.array[int], bits: int, flags: wp.array[wp.int32]):
    """One thread = one world: ``flags[w] |= overflow[w] & bits`` (after every physics substep;
    Newton clears ``overflow`` at the start of each substep)."""
    w = wp.tid()
    flags[w] = flags[w] | (overflow[w] & bits)


_POOL_BROADPHASE, _POOL_NARROWPHASE = int(_O.BROADPHASE), int(_O.NARROWPHASE)


@wp.kernel(enable_backward=False)
def fold_pool_overflow(nacon: wp.array[int], ncollision: wp.array[int], naconmax: int, flags: wp.array[wp.int32]):
    """One thread = one world: the contact-pool bits of a collision pass run outside a physics
    step (`mujoco_warp.collision` alone; MuJoCo Warp sets them at the end of its step):
    ``flags[w] |= BROADPHASE`` if more candidate pairs than ``naconmax`` were wanted,
    ``| NARROWPHASE`` if more contacts were. The pool is shared, so every world gets them."""
    w = wp.tid()
    f = flags[w]
    if ncollision[0] > naconmax:
        f = f | _POOL_BROADPHASE
    if nacon[0] > naconmax:
        f = f | _POOL_NARROWPHASE
    flags[w] = f


class PeakCounter:
    """Running maxima over the substeps it is called after (``counter()``; kernels only, so it
    can sit inside a captured graph). ``solver`` is a `newton.solvers.SolverMuJoCo`."""

    def __init__(self, solver):
        d = solver.mjw_data
        self._d = d
        self.world_count, self.naconmax, self.njmax = int(d.nworld), int(d.naconmax), int(d.njmax)
        dev = d.nefc.device
        self._counts = wp.zeros(self.world_count, dtype=int, device=dev)
        self.peak_contacts = wp.zeros(self.world_count, dtype=int, device=dev)
        self.peak_constraints = wp.zeros(self.world_count, dtype=int, device=dev)
        self.peak_totals = wp.zeros(2, dtype=int, device=dev)

    def __call__(self) -> None:
        d = self._d
        wp.launch(count_world_contacts, dim=self.naconmax, inputs=[d.nacon, d.contact.worldid], outputs=[self._counts],
                  device=self._counts.device)
        wp.launch(fold_peaks, dim=self.world_count, inputs=[self._counts, d.nefc, d.nacon, d.ncollision],
                  outputs=[self.peak_contacts, self.peak_constraints, self.peak_totals], device=self._counts.device)

    def summary(self) -> dict:
        """The measurement (host copies): per-world peaks (lists), their maxima, the pool's
        peak total contacts and candidate pairs, the allocated sizes and whether any peak
        exceeded them."""
        con, efc, tot = self.peak_contacts.numpy(), self.peak_constraints.numpy(), self.peak_totals.numpy()
        out = {
            "worlds": self.world_count,
            "naconmax": self.naconmax, "nconmax": self.naconmax // self.world_count, "njmax": self.njmax,
            "peak_contacts_total": int(tot[0]), "peak_collision_pairs_total": int(tot[1]),
            "peak_contacts_per_world": int(con.max()), "peak_constraints_per_world": int(efc.max()),
            "contacts_per_world": con.tolist(), "constraints_per_world": efc.tolist(),
        }
        out["overflow"] = bool(out["peak_contacts_total"] > self.naconmax or out["peak_constraints_per_world"] > self.njmax)
        return out


def sizes_from_peaks(peaks: dict, margin: float) -> tuple[int, int]:
    """(nconmax, njmax) from a measurement: the pool's peak total contacts per world and the
    largest per-world constraint rows, each times (1 + margin), rounded up, at least 1."""
    nconmax = math.ceil(peaks["peak_contacts_total"] / peaks["worlds"] * (1.0 + margin))
    njmax = math.ceil(peaks["peak_constraints_per_world"] * (1.0 + margin))
    return max(1, nconmax), max(1, njmax)


def read_peaks(path: str | Path) -> dict:
    """A measurement file's contents; raises ValueError with one line naming the file and the problem."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
    except OSError as e:
        raise ValueError(f"{p}: cannot read the capacity measurement ({e.strerror or e})") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"{p}: not JSON ({e.msg} at line {e.lineno})") from None
    need = ("worlds", "peak_contacts_total", "peak_constraints_per_world")
    if not isinstance(data, dict) or any(not isinstance(data.get(k), int) or data[k] < (1 if k == "worlds" else 0)
                                         for k in need):
        raise ValueError(f"{p}: a capacity measurement needs the non-negative integers {', '.join(need)} "
                         "(experiments/measure_capacity.py writes them)")
    return data

