"""One control step of the whole fleet: who drives by which rule at this step.

HVs drive IDM with noise, or follow a perturbation while one is active. RVs drive IDM with noise until the end
of warm-up (or, with ``rv.warmup_driver: sumo_idm``, SUMO's own IDM, as the original's RL RVs did), then their
registered controller, clipped to the RV acceleration bound. Finally a cap on the next speed (``failsafe``) stands
in for SUMO's speed mode 25 of the original runs: a Krauss safe speed, or SUMO's IDM speed itself
(``failsafe.model``); ``failsafe.scope: none`` turns it off and lets collisions happen (and be counted). The same
object drives every backend, so SUMO and any other ring see identical commands for identical states.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np

from carl_lib.config import Config
from carl_lib.controllers import get_controller, idm, idm_noise
from carl_lib.controllers.neighbourhood import Neighbourhood
from carl_lib.perturbation.sampler import CloseHeadwayModel, PerturbationSchedule
from carl_lib.sim.ring import Fleet
from carl_lib.sim.sumo_idm import SumoIDMType, sumo_idm_speed


def safe_speed(gap: np.ndarray, leader_speed: np.ndarray, decel: float, reaction_s: float) -> np.ndarray:
    """Largest speed from which a vehicle can still stop behind a leader that brakes at the same rate
    (Krauss): v = -b tau + sqrt((b tau)^2 + v_l^2 + 2 b gap)."""
    bt = decel * reaction_s
    return -bt + np.sqrt(bt * bt + leader_speed**2 + 2.0 * decel * np.maximum(gap, 0.0))


class FleetController:
    """Stateful wrapper around the pure controller functions for one rollout.

    Parameters
    ----------
    cfg : Config
        The profile.
    fleet : Fleet
        Vehicle roles; ``fleet.controller`` names the RV controller in the registry (None: the RV accelerations
        are passed to :meth:`accelerations`, e.g. a policy's actions).
    rng : numpy.random.Generator, or a sequence of them
        Source of the IDM noise, drawn for all vehicles at every step, whatever the method. A sequence drives a
        fleet of that many rings side by side (rollouts batched on the twin): ring b draws its noise from rng b,
        exactly as it would alone.
    schedule : PerturbationSchedule, or a sequence of them (one per ring), optional
        Perturbations of this rollout.
    bc_model : callable, optional
        Behavioural-cloning model for perturbed HVs at close headway; without it the sampled intensity is used
        there too, and a warning says so once.
    noise_block : int
        Steps of noise drawn at once (1: every step). Only for generators that draw nothing else: a block draws
        the same numbers as that many steps one by one (numpy's generators fill arrays in order), but ahead of
        time, so another draw from the same generator in between would see a different stream.
    """

    def __init__(
        self,
        cfg: Config,
        fleet: Fleet,
        rng: np.random.Generator | Sequence[np.random.Generator],
        schedule: PerturbationSchedule | Sequence[PerturbationSchedule] | None = None,
        bc_model: CloseHeadwayModel | None = None,
        noise_block: int = 1,
    ) -> None:
        self.cfg = cfg
        self.fleet = fleet
        self.rngs = list(rng) if isinstance(rng, Sequence) else [rng]
        schedules = list(schedule) if isinstance(schedule, Sequence) else [schedule]
        self.schedules = schedules if any(s is not None for s in schedules) else []
        self.n_rings = len(self.rngs)
        if self.schedules and len(self.schedules) != self.n_rings:
            raise ValueError(f"{len(self.schedules)} perturbation schedules for {self.n_rings} rings")
        self.bc_model = bc_model
        if noise_block < 1:
            raise ValueError(f"noise_block must be at least 1, got {noise_block}")
        self.noise_block = noise_block
        self._noise_rows: np.ndarray | None = None
        self._noise_next = 0
        fs = cfg.failsafe
        self.vtype = SumoIDMType(fs.accel_mps2, fs.decel_mps2, fs.tau_s, fs.min_gap_m)
        self.min_gap = np.where(fleet.is_rv & fleet.wu_type, fs.wu_rv_min_gap_m or fs.min_gap_m, fs.min_gap_m)
        frozen = np.zeros_like(fleet.is_rv) if fleet.frozen_leader is None else fleet.frozen_leader
        by_sumo = fleet.is_rv & ~frozen & fleet.rl & (cfg.rv.warmup_driver == "sumo_idm")
        self.sumo_warmup_index = np.flatnonzero(by_sumo)
        """RVs that SUMO's own IDM drives during warm-up."""
        self.spec = get_controller(fleet.controller) if fleet.controller else None
        self.params = self.spec.params(cfg) if self.spec else None
        self.rv_index = np.flatnonzero(fleet.is_rv)
        self.memory = None
        self.rv_active = False
        self.bc_calls_per_ring = np.zeros(self.n_rings, dtype=int)
        self._warned_no_bc = False
        self._window_start, self._table = _side_by_side(self.schedules, cfg.ring.n_vehicles)

    @property
    def bc_calls(self) -> int:
        """Vehicle steps driven by the behavioural-cloning model, all rings together."""
        return int(self.bc_calls_per_ring.sum())

    def _noise(self, n: int) -> np.ndarray:
        if self.noise_block == 1:
            return self.draw_noise(n, None)
        if self._noise_rows is None or self._noise_next == len(self._noise_rows):
            self._noise_rows, self._noise_next = self.draw_noise(n, self.noise_block), 0
            self._noise_rows.flags.writeable = False  # rows are views: a caller must not change later steps' noise
        row = self._noise_rows[self._noise_next]
        if len(row) != n:
            raise ValueError(f"noise for {n} vehicles asked of a block drawn for {len(row)}")
        self._noise_next += 1
        return row

    def draw_noise(self, n: int, steps: int | None) -> np.ndarray:
        """Noise of every vehicle for one step (``steps`` None) or for ``steps`` steps (one row each)."""
        idm, dt = self.cfg.idm, self.cfg.ring.step_s
        size = lambda k: k if steps is None else (steps, k)  # noqa: E731
        if self.n_rings == 1:
            return idm_noise(self.rngs[0], size(n), idm, dt)
        return np.concatenate([idm_noise(r, size(n // self.n_rings), idm, dt) for r in self.rngs], axis=-1)

    def _perturbations(self, step: int) -> np.ndarray | None:
        """Active intensities of every vehicle at ``step`` (NaN: not perturbed), or None when none can be."""
        if self._table is None:
            return None
        k = step - self._window_start
        return self._table[k] if 0 <= k < len(self._table) else None

    def accelerations(
        self, step: int, nb: Neighbourhood, rv_accel: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Accelerations of every vehicle for the transition step -> step + 1, and the perturbed mask.

        ``rv_accel`` (one per RV, e.g. a policy's actions) replaces the RV controller after warm-up.
        """
        dt = self.cfg.ring.step_s
        noise = self._noise(len(nb.speed))
        accel, _ = idm(nb, self.cfg.idm)
        accel = accel + noise
        perturbed = np.zeros(len(accel), dtype=bool)

        row = self._perturbations(step)
        if row is not None:
            perturbed = ~np.isnan(row)
            if perturbed.any():
                accel[perturbed] = row[perturbed] + noise[perturbed]
                close = perturbed & (nb.gap <= self.cfg.perturbation.close_headway_m)
                if close.any():
                    self._close_headway(close, nb, accel, noise)

        if len(self.rv_index) and step >= self.cfg.ring.warmup_steps:
            if rv_accel is None:
                if self.spec is None:
                    raise RuntimeError(f"method {self.fleet.method!r} has no controller: pass its RV accelerations")
                if not self.rv_active:
                    self.memory = self.spec.init_memory(len(self.rv_index), self.params)
                    self.rv_active = True
                rv_accel, self.memory = self.spec.accel(nb.subset(self.rv_index), self.params, self.memory, dt)
            bound = self.cfg.rv.accel_bound_mps2
            accel[self.rv_index] = np.clip(rv_accel, -bound, bound)
        elif len(self.sumo_warmup_index):
            i = self.sumo_warmup_index
            accel[i] = (self._sumo_idm_speed(nb.subset(i), self.min_gap[i]) - nb.speed[i]) / dt
        return self._failsafe(accel, nb), perturbed

    def _sumo_idm_speed(self, nb: Neighbourhood, min_gap: np.ndarray) -> np.ndarray:
        ring = self.cfg.ring
        return sumo_idm_speed(nb.gap, nb.speed, nb.leader_speed, self.vtype, ring.speed_limit_mps, ring.step_s, min_gap)

    def _failsafe(self, accel: np.ndarray, nb: Neighbourhood) -> np.ndarray:
        scope = self.cfg.failsafe.scope
        if scope == "none":
            return accel
        dt = self.cfg.ring.step_s
        fs = self.cfg.failsafe
        if fs.model == "sumo_idm":
            cap = (self._sumo_idm_speed(nb, self.min_gap) - nb.speed) / dt
        else:
            cap = (safe_speed(nb.gap - self.min_gap, nb.leader_speed, fs.decel_mps2, dt) - nb.speed) / dt
        if scope == "hv":
            cap = np.where(self.fleet.is_rv, np.inf, cap)
        return np.minimum(accel, cap)

    def warn_no_bc_model(self) -> None:
        """Say once per rollout that perturbed HVs at close headway drive their sampled intensity."""
        if not self._warned_no_bc:
            warnings.warn(
                "no behavioural-cloning model given: perturbed HVs at close headway use the sampled intensity "
                "(run notebook 03 to train the model)",
                stacklevel=4,
            )
            self._warned_no_bc = True

    def _close_headway(self, close: np.ndarray, nb: Neighbourhood, accel: np.ndarray, noise: np.ndarray) -> None:
        if self.bc_model is None:
            self.warn_no_bc_model()
            return
        per_ring = close.reshape(self.n_rings, -1)
        self.bc_calls_per_ring += per_ring.sum(axis=1)
        # ring by ring: the model sees exactly the rows a ring alone would give it (a batched matrix product can
        # round differently with its row count, and chaotic rings amplify the last bit)
        n = per_ring.shape[1]
        for b in np.flatnonzero(per_ring.any(axis=1)):
            mask = np.zeros_like(close)
            mask[b * n : (b + 1) * n] = per_ring[b]
            accel[mask] = np.asarray(self.bc_model(nb.gap[mask], nb.speed[mask], nb.leader_speed[mask])) + noise[mask]


def _side_by_side(schedules: list, n: int) -> tuple[int, np.ndarray | None]:
    """The rings' perturbation tables as one (steps, rings x vehicles) table over the union of their windows, NaN
    where a ring has none, and its first step: one row lookup a step instead of one per ring."""
    present = [s for s in schedules if s is not None]
    if not present:
        return 0, None
    if len(schedules) == 1:
        return present[0].window_start, present[0].table
    start = min(s.window_start for s in present)
    end = max(s.window_start + len(s.table) for s in present)
    table = np.full((end - start, len(schedules) * n), np.nan)
    for b, s in enumerate(schedules):
        if s is not None:
            table[s.window_start - start : s.window_start - start + len(s.table), b * n : (b + 1) * n] = s.table
    table.flags.writeable = False  # rows are handed out as views
    return start, table
