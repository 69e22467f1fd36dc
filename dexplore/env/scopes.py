"""The env's reference scopes (RSE state): counts, envelopes and start-frame weights.

Counts arrive as per-step increments (``visits_delta``, ``fails_delta``, ``rollouts_delta``,
written by ``dexplore_kernels.scope_record`` and ``scope_record_rollouts`` inside the step) so that a distributed run can sum the
increments of every rank before they are folded in: all ranks then share one set of scopes.
``fold_and_update`` (once per PPO iteration) adds the increments, decays the counts by
``scope_decay ** (steps / scope_update_interval)`` for the ``steps`` control steps since the last
update (so the statistics fade at one rate per control step, whatever the rollout length), recomputes the envelopes
(``dexplore_kernels.scope_update``: each criterion from its own failure ratio, or all from the
any-criterion ratio, per ``scope_failure_ratio``; frozen at ``kappa_fixed`` without RSE) and the
prioritized start distribution (uniform without RSE or prioritization).

Checkpointed state: the counts, their pending increments and the envelopes. A state written
before the rollout counts kept one column per criterion (``rollouts`` of shape (S, F, 2)) loads
under ``scope_failure_ratio="any"``, exactly (its per-criterion columns start at zero and only the
plot reads them), and is refused under "per_criterion", whose envelopes it cannot continue.
"""

from __future__ import annotations

import numpy as np
import torch
import warp as wp

import dexplore_kernels as dk
from dexplore_kernels.scopes import ROLLOUT_COLUMNS

from . import step_kernels as sk
from .config import EnvConfig

__all__ = ["ReferenceScopes", "SCOPE_CRITERIA"]

SCOPE_CRITERIA = ("keypoints", "object_position", "object_rotation", "surface_vectors", "contacts")
"""Envelope columns: criteria I-V."""


class ReferenceScopes:
    def __init__(self, bank, cfg: EnvConfig, device):
        self.cfg, self.bank = cfg, bank
        s, f = len(bank.names), bank.frames_max
        kappa0 = cfg.kappa_init if cfg.rse else cfg.kappa_fixed
        with wp.ScopedDevice(device):
            self.kappa_init = wp.array(np.asarray(kappa0, np.float32), dtype=float)
            self.kappa_min = wp.array(np.asarray(cfg.kappa_min if cfg.rse else cfg.kappa_fixed, np.float32), dtype=float)
            self.visits, self.fails = wp.zeros((s, f), dtype=float), wp.zeros((s, f, 5), dtype=float)
            self.visits_delta, self.fails_delta = wp.zeros((s, f), dtype=float), wp.zeros((s, f, 5), dtype=float)
            self.rollouts = wp.zeros((s, f, ROLLOUT_COLUMNS), dtype=float)
            self.rollouts_delta = wp.zeros((s, f, ROLLOUT_COLUMNS), dtype=float)
            self.envelope = wp.zeros((s, f, len(SCOPE_CRITERIA)), dtype=float)
            self.weights, self.cdf = wp.zeros((s, f), dtype=float), wp.zeros((s, f), dtype=float)
            dk.scope_reset(self.kappa_init, self.visits, self.fails, self.rollouts, self.envelope)
            self._update_weights()
        self.updates = 0
        self.pending_steps = 0
        """Control steps since the last fold (the env counts them; they set the decay)."""
        self.hold_envelopes = False
        """Keep the envelopes where they are while the counts and start weights update (the
        distiller's env: prioritized starts and ADR as in training, envelopes at ``kappa_init``)."""

    @property
    def frozen(self) -> bool:
        return not self.cfg.rse or self.hold_envelopes

    def record(self, seq, frame, criterion, episode_len, done) -> None:
        dk.scope_record(seq, frame, criterion, self.visits_delta, self.fails_delta)
        dk.scope_record_rollouts(seq, frame, episode_len, done, criterion, self.rollouts_delta,
                                 window=self.cfg.scope_rollout_window)

    def delta_tensors(self) -> list[torch.Tensor]:
        return [wp.to_torch(self.visits_delta), wp.to_torch(self.fails_delta), wp.to_torch(self.rollouts_delta)]

    def decay_factor(self) -> float:
        """The factor the next fold decays the counts by: ``scope_decay`` per
        ``scope_update_interval`` control steps (1 when no step was taken)."""
        return float(self.cfg.scope_decay) ** (self.pending_steps / self.cfg.scope_update_interval)

    def fold_and_update(self) -> None:
        wp.launch(sk.add_inplace_2d, dim=self.visits.shape, inputs=[self.visits_delta], outputs=[self.visits])
        wp.launch(sk.add_inplace_3d, dim=self.fails.shape, inputs=[self.fails_delta], outputs=[self.fails])
        wp.launch(sk.add_inplace_3d, dim=self.rollouts.shape, inputs=[self.rollouts_delta], outputs=[self.rollouts])
        self.visits_delta.zero_()
        self.fails_delta.zero_()
        self.rollouts_delta.zero_()
        dk.scope_update(self.kappa_init, self.kappa_min, self.bank.arrays.length, self.visits, self.fails,
                        self.rollouts, self.envelope, min_visits=self.cfg.scope_min_visits, decay=self.decay_factor(),
                        freeze=self.frozen, per_criterion=self.cfg.scope_failure_ratio == "per_criterion")
        self._update_weights()
        self.updates += 1
        self.pending_steps = 0

    def _update_weights(self) -> None:
        mix = self.cfg.priority_uniform_mix if (self.cfg.rse and self.cfg.prioritized) else 1.0
        dk.start_weights(self.visits, self.fails, self.bank.arrays.length, self.weights, self.cdf, uniform_mix=mix,
                         first_frame=self.cfg.first_frame_starts)

    def state_dict(self) -> dict:
        t = lambda a: wp.to_torch(a).detach().cpu().clone()
        return {"kappa": t(self.envelope), "visits": t(self.visits), "fails": t(self.fails),
                "visits_delta": t(self.visits_delta), "fails_delta": t(self.fails_delta),
                "rollouts": t(self.rollouts), "rollouts_delta": t(self.rollouts_delta),
                "lengths": torch.as_tensor(self.bank.lengths), "sequence_names": list(self.bank.names),
                "criteria": list(SCOPE_CRITERIA), "updates": int(self.updates), "rse": bool(self.cfg.rse),
                "failure_ratio": str(self.cfg.scope_failure_ratio),
                "pending_steps": int(self.pending_steps)}

    def load_state_dict(self, state: dict) -> None:
        if list(state["sequence_names"]) != list(self.bank.names):
            raise ValueError("checkpoint scopes belong to another corpus: sequence names differ")
        if not torch.equal(torch.as_tensor(state["lengths"]).cpu(), torch.as_tensor(self.bank.lengths)):
            raise ValueError("checkpoint scopes belong to another version of the corpus: sequence lengths differ")
        pairs = (("kappa", self.envelope), ("visits", self.visits), ("fails", self.fails),
                 ("visits_delta", self.visits_delta), ("fails_delta", self.fails_delta),
                 ("rollouts", self.rollouts), ("rollouts_delta", self.rollouts_delta))
        missing = [key for key, _ in pairs if key not in state]
        if missing:
            raise ValueError(f"checkpoint scopes lack {missing} (written by an older dexplore?)")
        state = self._upgrade_rollouts(state)
        for key, arr in pairs:
            if tuple(state[key].shape) != tuple(arr.shape):
                raise ValueError(f"checkpoint scopes {key!r} have shape {tuple(state[key].shape)}, this env needs "
                                 f"{tuple(arr.shape)} (criteria {list(state.get('criteria', []))} vs "
                                 f"{list(SCOPE_CRITERIA)}: written by an older dexplore?)")
        for key, arr in pairs:
            wp.to_torch(arr).copy_(state[key].to(wp.to_torch(arr).device))
        self.updates = int(state["updates"])
        self.pending_steps = int(state.get("pending_steps", 0))  # older checkpoints: saved right after a fold
        self._update_weights()

    def _upgrade_rollouts(self, state: dict) -> dict:
        """A state whose rollout counts have the two columns of the any-criterion rule (N_total,
        N_fail) gets zero per-criterion columns under scope_failure_ratio "any"; under
        "per_criterion" it is refused (ValueError naming the field)."""
        old = state["rollouts"]
        if old.ndim != 3 or old.shape[-1] != 2 or tuple(old.shape[:2]) != tuple(self.rollouts.shape[:2]):
            return state
        if self.cfg.scope_failure_ratio != "any":
            raise ValueError("checkpoint scopes count failed rollouts for all criteria together (written before "
                             "the per-criterion counts); resume it with scope_failure_ratio='any' "
                             "(--scope-failure-ratio any), or start a new run")
        pad = lambda t: torch.cat([t, torch.zeros(*t.shape[:2], ROLLOUT_COLUMNS - 2, dtype=t.dtype)], -1)  # noqa: E731
        return {**state, "rollouts": pad(old.cpu()), "rollouts_delta": pad(state["rollouts_delta"].cpu())}
