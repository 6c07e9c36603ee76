"""A NumPy twin of the SUMO ring: B independent rings stepped together, for fast training and rollouts.

It integrates as SUMO does with the suite's settings (Euler: v' = clip(v + a dt, 0, v_max), then x' = x + v' dt;
leaders by ring order; the same collision rule, a negative gap) and is driven by the same
:class:`~carl_lib.sim.control.FleetController` and controller functions. Fuel is SUMO's HBEFA3 model in NumPy
(:mod:`carl_lib.sim.fuel`).

Positions are kept one of two ways. With ``sumo_positions`` (evaluation rollouts, ``rollout.backend: twin``) as
SUMO keeps them: each vehicle's position on its arc, the step's advance added to it and the arc's length taken
off when it passes the arc's end, and the unwrapped position read back from it as the SUMO ring reads it; a
rollout then equals SUMO's bit for bit, fuel aside (within 1e-6 where both burn; a step at the coasting
cut-off's edge can burn on one backend only), on arcs as long as SUMO reads them. Without (training, whose
policies were trained so), the unwrapped distance itself is advanced on a lap of exactly L, which agrees with
SUMO to round-off, a difference chaotic rings amplify over thousands of steps.

The B rings are laid side by side as one fleet of B x N vehicles: ring b holds vehicles b N .. b N + N - 1, so
the flat arrays go straight into the vectorised controllers.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from carl_lib.config import RingConfig
from carl_lib.sim.fuel import hbefa3_fuel_mg_per_s
from carl_lib.sim.ring import (
    Fleet,
    RingState,
    edge_offsets,
    initial_positions,
    next_speed,
    sumo_lane_length,
    sumo_placement,
    travelled_from_lanes,
)


def stack_fleets(fleets: Sequence[Fleet]) -> Fleet:
    """The fleets of B rings (one method, one ring size, any RV shares) as a single flat fleet; ids get a ring
    prefix."""
    first = fleets[0]
    for f in fleets:
        if (f.method, f.controller, len(f.ids), f.rl, f.wu_type) != (
            first.method,
            first.controller,
            len(first.ids),
            first.rl,
            first.wu_type,
        ):
            raise ValueError(
                "rings side by side share one method, controller, size and kind of RV: "
                f"{f.method!r}/{f.controller!r} with {len(f.ids)} vehicles (rl={f.rl}, wu_type={f.wu_type}) beside "
                f"{first.method!r}/{first.controller!r} with {len(first.ids)} (rl={first.rl}, wu_type={first.wu_type})"
            )
    ids = tuple(f"r{b}_{vid}" for b, f in enumerate(fleets) for vid in f.ids)
    is_rv = np.concatenate([f.is_rv for f in fleets])
    frozen = np.concatenate(
        [np.zeros(len(f.ids), bool) if f.frozen_leader is None else f.frozen_leader for f in fleets]
    )
    return Fleet(ids, is_rv, first.method, first.controller, rl=first.rl, frozen_leader=frozen, wu_type=first.wu_type)


class TwinRing:
    """B rings of ``ring.n_vehicles`` each, with the same interface as :class:`~carl_lib.sim.sumo_ring.SumoRing`.

    States are flat arrays of B x N entries; :meth:`neighbourhood` computes gaps within each ring.
    """

    def __init__(self, ring: RingConfig, n_rings: int = 1, fuel: bool = True, sumo_positions: bool = False) -> None:
        self.x0 = initial_positions(ring)  # validates the ring
        self.ring = ring
        self.n_rings = n_rings
        self.fuel = fuel
        """Whether to compute fuel (False: NaN, for training, which never reads it)."""
        self.sumo_positions = sumo_positions
        """Whether to keep positions on arcs as SUMO does (see the module)."""
        self._offsets, self._lane_length = edge_offsets(ring), sumo_lane_length(ring)
        self.state: RingState | None = None
        self._edge: np.ndarray | None = None
        self._lane_pos: np.ndarray | None = None

    def __enter__(self) -> TwinRing:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self.state = None

    def reset(self) -> RingState:
        n = self.n_rings * self.ring.n_vehicles
        speed = np.full(n, self.ring.initial_speed_mps)
        travelled = np.tile(self.x0, self.n_rings)
        if self.sumo_positions:
            edge, lane_pos = sumo_placement(self.x0, self.ring)
            self._edge, self._lane_pos = np.tile(edge, self.n_rings), np.tile(lane_pos, self.n_rings)
            travelled = travelled_from_lanes(travelled, self._ring_pos(), self.ring)
        self.state = RingState(step=0, travelled=travelled, speed=speed, fuel_mg_per_s=self._fuel(speed, np.zeros(n)))
        return self.state

    def _ring_pos(self) -> np.ndarray:
        return self._offsets[self._edge] + self._lane_pos

    def _fuel(self, speed: np.ndarray, accel: np.ndarray) -> np.ndarray:
        return hbefa3_fuel_mg_per_s(speed, accel) if self.fuel else np.full(len(speed), np.nan)

    def step(self, accel: np.ndarray) -> RingState:
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        v_next = next_speed(self.state.speed, accel, self.ring)
        dt = self.ring.step_s
        if self.sumo_positions:
            lane_pos = self._lane_pos + v_next * dt
            passed = lane_pos > self._lane_length  # onto the next arc, as SUMO moves a vehicle on
            self._lane_pos = np.where(passed, lane_pos - self._lane_length, lane_pos)
            self._edge = np.where(passed, (self._edge + 1) % len(self._offsets), self._edge)
            travelled = travelled_from_lanes(self.state.travelled, self._ring_pos(), self.ring)
        else:
            travelled = self.state.travelled + v_next * dt
        self.state = RingState(
            step=self.state.step + 1,
            travelled=travelled,
            speed=v_next,
            fuel_mg_per_s=self._fuel(v_next, (v_next - self.state.speed) / dt),
        )
        return self.state
