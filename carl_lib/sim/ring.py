"""Ring geometry and state as arrays, independent of the simulator backend.

Vehicles are indexed 0..N-1 in ring order: vehicle i starts at i * L / N and its leader is i + 1 (mod N). On a
single-lane ring nobody overtakes, so the order never changes; an overlap shows up as a negative gap and is
counted as a collision, never hidden.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from carl_lib.config import RingConfig
from carl_lib.controllers.neighbourhood import Neighbourhood


class RingSetupError(ValueError):
    """The ring cannot hold the requested vehicles, or a penetration is out of range."""


@dataclass(frozen=True)
class Fleet:
    """Who is who on the ring: vehicle ids, which are RVs and the RV method."""

    ids: tuple[str, ...]
    is_rv: np.ndarray
    method: str
    controller: str | None = None
    """Registered controller that drives the RVs after warm-up; None: their accelerations are passed in (policies)."""
    rl: bool = False
    """The RVs are driven by RL policies (the original's RLController, which SUMO drove in warm-up)."""
    frozen_leader: np.ndarray | None = None
    """Per vehicle: a frozen trained leader ahead of RL followers (the original's TrainedAgentController, which
    drove the humans' IDM in warm-up); None: none."""
    wu_type: bool = False
    """The RVs are Wu et al.'s, of a vType of their own (SUMO's default minGap in the original)."""

    @property
    def n_rv(self) -> int:
        return int(self.is_rv.sum())


def rv_count(n_vehicles: int, penetration: float) -> int:
    """Whole number of RVs for a penetration: 5, 20, 40, 60 % of 22 give 1, 4, 9, 13 (the paper's rounding)."""
    if not 0.0 <= penetration <= 1.0:
        raise RingSetupError(f"penetration must lie in [0, 1], got {penetration}")
    return int(np.floor(n_vehicles * penetration + 0.5))


WU_HUMAN_BLOCKS: dict[int, tuple[int, ...]] = {
    4: (4, 5, 4, 5),
    9: (1, 2, 1, 2, 1, 2, 1, 2, 1),
    13: (1, 1, 1, 1, 1, 0, 1, 0, 1, 0, 1, 0, 1),
}
"""The blocks of humans between Wu's RVs in the original's dispersed rings of 22 vehicles, from vehicle 0 on, by RV
count (facts §1: their params.json; block k lies behind RV k, column i + 1 being ahead of column i); other counts
spread the humans as evenly as whole numbers allow."""


def rv_columns(n_vehicles: int, n_rv: int, dispersed: bool = False) -> np.ndarray:
    """Ring columns of the RVs: one platoon at the end, or dispersed, each RV just ahead of its block of humans (a
    ring starts with a block, so vehicle 0 stays a human whenever there is one)."""
    if not dispersed or n_rv < 2:
        return np.arange(n_vehicles - n_rv, n_vehicles)
    n_hv = n_vehicles - n_rv
    blocks = WU_HUMAN_BLOCKS.get(n_rv) if n_vehicles == 22 else None
    if blocks is None:
        edges = np.floor(np.arange(n_rv + 1) * n_hv / n_rv + 0.5).astype(int)
        blocks = tuple(np.diff(edges))
    return np.cumsum(np.asarray(blocks) + 1) - 1


def make_fleet(
    n_vehicles: int,
    penetration: float,
    method: str,
    controller: str | None = None,
    *,
    rl: bool = False,
    leads_followers: bool = False,
    wu_type: bool = False,
    dispersed: bool = False,
) -> Fleet:
    """HVs first, then the RVs as one consecutive platoon at the end (the original's order).

    The platoon's front RV (index N-1) follows HV 0; with one RV it is the only RV. ``leads_followers``: the
    method's front RV is a frozen leader when it has followers (CARL above 5 %). ``dispersed``: the RVs are spread
    among the humans instead (:func:`rv_columns`), as the original placed Wu's.
    """
    n_rv = rv_count(n_vehicles, penetration)
    if method == "idm" and n_rv:
        raise RingSetupError("method 'idm' is the 100 % HV baseline; use penetration 0 with it")
    is_rv = np.zeros(n_vehicles, dtype=bool)
    is_rv[rv_columns(n_vehicles, n_rv, dispersed)] = True
    ids = tuple(f"rv_{i}" if rv else f"hv_{i}" for i, rv in enumerate(is_rv))
    frozen_leader = np.zeros(n_vehicles, dtype=bool)
    frozen_leader[-1] = leads_followers and n_rv > 1
    return Fleet(ids, is_rv, method, controller, rl=rl, frozen_leader=frozen_leader, wu_type=wu_type)


def check_ring(ring: RingConfig) -> None:
    """Refuse rings that cannot hold their vehicles with a positive gap, with the fix in the message."""
    if ring.n_vehicles < 2:
        raise RingSetupError(f"a ring needs at least 2 vehicles, got {ring.n_vehicles}")
    if not 0.0 <= ring.bunching_m < ring.length_m:
        raise RingSetupError(f"bunching_m must lie in [0, length_m), got {ring.bunching_m}")
    spacing = (ring.length_m - ring.bunching_m) / ring.n_vehicles
    if spacing <= ring.vehicle_length_m:
        need = ring.n_vehicles * ring.vehicle_length_m + ring.bunching_m
        raise RingSetupError(
            f"ring of {ring.length_m} m is too short for {ring.n_vehicles} vehicles of {ring.vehicle_length_m} m "
            f"(spacing {spacing:.2f} m leaves no gap); use length_m > {need} or fewer vehicles"
        )
    if ring.step_s <= 0:
        raise RingSetupError(f"step_s must be positive, got {ring.step_s}")


def starting_ring(ring: RingConfig, family: str) -> RingConfig:
    """The ring a run of a method ``family`` ("classic" or "rl") starts on: bunched as ``bunching_scope`` says."""
    if ring.bunching_scope == "rl" and family != "rl" and ring.bunching_m:
        return dataclasses.replace(ring, bunching_m=0.0)
    return ring


def initial_positions(ring: RingConfig) -> np.ndarray:
    """Front-bumper positions of the evenly spaced vehicles, in metres along the ring: spread over
    ``length_m - bunching_m`` (FLOW's bunching), so the last vehicle has ``bunching_m`` more room ahead."""
    check_ring(ring)
    return np.arange(ring.n_vehicles) * ((ring.length_m - ring.bunching_m) / ring.n_vehicles)


@dataclass
class RingState:
    """The ring at one step. ``travelled`` is unwrapped: initial position plus distance driven."""

    step: int
    travelled: np.ndarray
    speed: np.ndarray
    fuel_mg_per_s: np.ndarray

    def ring_pos(self, length_m: float) -> np.ndarray:
        return np.mod(self.travelled, length_m)


def neighbourhood(state: RingState, ring: RingConfig, n_rings: int = 1) -> Neighbourhood:
    """Gaps and neighbour speeds by ring order; the last vehicle's leader is vehicle 0, one lap ahead.

    With ``n_rings`` > 1 the state holds that many rings side by side (ring b: vehicles b N .. b N + N - 1).
    """
    x = state.travelled.reshape(n_rings, -1)
    v = state.speed.reshape(n_rings, -1)
    # slicing instead of np.roll: this runs every step and roll costs more than the rest of it
    gap = np.concatenate((x[:, 1:], x[:, :1] + ring.length_m), axis=1) - x - ring.vehicle_length_m
    return Neighbourhood(
        speed=state.speed,
        gap=gap.ravel(),
        leader_speed=np.concatenate((v[:, 1:], v[:, :1]), axis=1).ravel(),
        follower_gap=np.concatenate((gap[:, -1:], gap[:, :-1]), axis=1).ravel(),
        follower_speed=np.concatenate((v[:, -1:], v[:, :-1]), axis=1).ravel(),
    )


def next_speed(speed: np.ndarray, accel: np.ndarray, ring: RingConfig) -> np.ndarray:
    """Euler speed update as FLOW applies it: v + a dt, floored at 0 and capped at the speed limit."""
    # np.clip's values (a -0.0 kept, as clip keeps it), without its wrapper's cost: this runs every step
    return np.minimum(np.maximum(0.0, speed + accel * ring.step_s), ring.speed_limit_mps)


def wrapped_displacement(before: np.ndarray, after: np.ndarray, length_m: float) -> np.ndarray:
    """Forward distance from ring position ``before`` to ``after``, in (-L/2, L/2].

    Centred so that round-off (a standing vehicle read back a hair behind itself) is not taken for a lap.
    """
    return length_m / 2.0 - np.mod(length_m / 2.0 - (after - before), length_m)


SUMO_EDGES = 4
"""The SUMO ring's arcs, each of length L/4."""


def sumo_lane_length(ring: RingConfig) -> float:
    """The length SUMO gives each arc: L/4 as the network file holds it (netconvert writes six decimals)."""
    return float(f"{ring.length_m / 4.0:.6f}")


def edge_offsets(ring: RingConfig) -> np.ndarray:
    """Ring position of each arc's start, as the SUMO ring adds it to a lane position."""
    return np.array([i * ring.length_m / 4.0 for i in range(SUMO_EDGES)])


def sumo_placement(x: np.ndarray, ring: RingConfig) -> tuple[np.ndarray, np.ndarray]:
    """Arc and lane position at which the SUMO ring inserts vehicles at ring positions ``x``."""
    quarter = ring.length_m / 4.0
    edge = np.array([min(int(xi // quarter), SUMO_EDGES - 1) for xi in x])
    return edge, np.array([float(xi - e * quarter) for xi, e in zip(x, edge)])


def travelled_from_lanes(reference: np.ndarray, ring_pos: np.ndarray, ring: RingConfig) -> np.ndarray:
    """Unwrapped positions from ring positions read back from arcs, nearest to ``reference`` (the last ones)."""
    return reference + wrapped_displacement(np.mod(reference, ring.length_m), ring_pos, ring.length_m)
