"""A NumPy twin of the SUMO ring: B independent rings stepped together, for fast training.

It integrates exactly as SUMO does with the suite's settings (Euler: v' = clip(v + a dt, 0, v_max), then
x' = x + v' dt; exact lap length; leaders by ring order; the same collision rule, a negative gap) and is driven
by the same :class:`~carl_lib.sim.control.FleetController` and controller functions. With B = 1 and the same seed it
reproduces a SUMO run to round-off, fuel included (SUMO's HBEFA3 model in NumPy, :mod:`carl_lib.sim.fuel`). It
trains the policies and, as ``rollout.backend: twin``, runs evaluation rollouts many at a time; the published
tables run in SUMO, the reference.

The B rings are laid side by side as one fleet of B x N vehicles: ring b holds vehicles b N .. b N + N - 1, so
the flat arrays go straight into the vectorised controllers.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from carl_lib.config import RingConfig
from carl_lib.sim.fuel import hbefa3_fuel_mg_per_s
from carl_lib.sim.ring import Fleet, RingState, initial_positions, next_speed


def stack_fleets(fleets: Sequence[Fleet]) -> Fleet:
    """The fleets of B rings (one method, one ring size, any RV shares) as a single flat fleet; ids get a ring
    prefix."""
    first = fleets[0]
    for f in fleets:
        if (f.method, f.controller, len(f.ids)) != (first.method, first.controller, len(first.ids)):
            raise ValueError(
                f"rings side by side share one method, controller and size: {f.method!r}/{f.controller!r} with "
                f"{len(f.ids)} vehicles beside {first.method!r}/{first.controller!r} with {len(first.ids)}"
            )
    ids = tuple(f"r{b}_{vid}" for b, f in enumerate(fleets) for vid in f.ids)
    is_rv = np.concatenate([f.is_rv for f in fleets])
    return Fleet(ids=ids, is_rv=is_rv, method=first.method, controller=first.controller)


class TwinRing:
    """B rings of ``ring.n_vehicles`` each, with the same interface as :class:`~carl_lib.sim.sumo_ring.SumoRing`.

    States are flat arrays of B x N entries; :meth:`neighbourhood` computes gaps within each ring.
    """

    def __init__(self, ring: RingConfig, n_rings: int = 1, fuel: bool = True) -> None:
        self.x0 = initial_positions(ring)  # validates the ring
        self.ring = ring
        self.n_rings = n_rings
        self.fuel = fuel
        """Whether to compute fuel (False: NaN, for training, which never reads it)."""
        self.state: RingState | None = None

    def __enter__(self) -> TwinRing:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self.state = None

    def reset(self) -> RingState:
        n = self.n_rings * self.ring.n_vehicles
        speed = np.full(n, self.ring.initial_speed_mps)
        self.state = RingState(
            step=0, travelled=np.tile(self.x0, self.n_rings), speed=speed, fuel_mg_per_s=self._fuel(speed, np.zeros(n))
        )
        return self.state

    def _fuel(self, speed: np.ndarray, accel: np.ndarray) -> np.ndarray:
        return hbefa3_fuel_mg_per_s(speed, accel) if self.fuel else np.full(len(speed), np.nan)

    def step(self, accel: np.ndarray) -> RingState:
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        v_next = next_speed(self.state.speed, accel, self.ring)
        dt = self.ring.step_s
        self.state = RingState(
            step=self.state.step + 1,
            travelled=self.state.travelled + v_next * dt,
            speed=v_next,
            fuel_mg_per_s=self._fuel(v_next, (v_next - self.state.speed) / dt),
        )
        return self.state
