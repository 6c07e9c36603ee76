"""The ring road in SUMO, driven from Python through libsumo (or TraCI, for debugging and benchmarks).

As in FLOW, SUMO only integrates: every vehicle has speed mode 0 and receives its next speed v + a dt each step,
so its own car-following model never acts. The network has four arc edges of L / 4 as netconvert writes it
(six decimals, :func:`~carl_lib.sim.ring.sumo_lane_length`; exact for the 260 m ring) and no internal links.
"""

from __future__ import annotations

import math
import os
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from carl_lib.config import RingConfig
from carl_lib.sim.ring import (
    Fleet,
    RingState,
    edge_offsets,
    initial_positions,
    next_speed,
    sumo_placement,
    travelled_from_lanes,
)

EDGES = ("bottom", "right", "top", "left")
EMISSION_CLASS = "HBEFA3/PC_G_EU4"
"""Set explicitly: SUMO 1.28 defaults to HBEFA4, the paper used HBEFA3 Euro 4 petrol cars."""

_live_libsumo: SumoRing | None = None


class SimulatorBusyError(RuntimeError):
    """libsumo holds one simulation per process; a second start would silently replace the first."""


def sumo_binary(name: str = "sumo") -> str:
    """Path of a SUMO tool from the eclipse-sumo wheel."""
    import sumo

    return os.path.join(sumo.SUMO_HOME, "bin", name)


def write_network(ring: RingConfig, folder: Path) -> Path:
    """Build ``ring.net.xml`` with netconvert: 4 nodes, 4 arcs of explicit length L/4, no internal links."""
    r = ring.length_m / (2.0 * math.pi)
    angles = [-math.pi / 2 + i * math.pi / 2 for i in range(4)]
    nodes = "".join(
        f'  <node id="{e}" x="{r * math.cos(a):.6f}" y="{r * math.sin(a):.6f}" type="priority"/>\n'
        for e, a in zip(EDGES, angles)
    )
    edges = []
    for i, (e, a0) in enumerate(zip(EDGES, angles)):
        shape = " ".join(
            f"{r * math.cos(a0 + k * math.pi / 16):.4f},{r * math.sin(a0 + k * math.pi / 16):.4f}" for k in range(9)
        )
        edges.append(
            f'  <edge id="{e}" from="{e}" to="{EDGES[(i + 1) % 4]}" numLanes="1" '
            f'speed="{ring.speed_limit_mps!r}" length="{ring.length_m / 4.0!r}" shape="{shape}"/>\n'
        )
    (folder / "ring.nod.xml").write_text(f"<nodes>\n{nodes}</nodes>\n")
    (folder / "ring.edg.xml").write_text(f"<edges>\n{''.join(edges)}</edges>\n")
    net = folder / "ring.net.xml"
    subprocess.run(
        [
            sumo_binary("netconvert"),
            "-n",
            str(folder / "ring.nod.xml"),
            "-e",
            str(folder / "ring.edg.xml"),
            "-o",
            str(net),
            "--precision",
            "6",
            "--no-internal-links",
            "true",
            "--no-turnarounds",
            "true",
            "--no-warnings",
            "true",
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    return net


def sumo_command(net: Path, ring: RingConfig, binary: str = "sumo") -> list[str]:
    """SUMO's options: Euler steps of step_s, no teleports, collisions detected but only counted."""
    return [
        sumo_binary(binary),
        "-n",
        str(net),
        "--step-length",
        repr(ring.step_s),
        "--no-step-log",
        "true",
        "--time-to-teleport",
        "-1",
        "--collision.action",
        "warn",
        "--collision.check-junctions",
        "true",
        "--no-warnings",
        "true",
        "--seed",
        "0",
    ]


class SumoRing:
    """A live SUMO ring. Use as a context manager; :meth:`reset` places the fleet, :meth:`step` advances it.

    Parameters
    ----------
    ring : RingConfig
        Geometry and clock.
    fleet : Fleet
        Vehicle ids in ring order.
    backend : {"libsumo", "traci"}
        libsumo runs SUMO in this process (fast, one per process); TraCI talks to a SUMO subprocess over a socket.
    max_steps : int
        Longest run the routes must last.
    """

    def __init__(self, ring: RingConfig, fleet: Fleet, backend: str = "libsumo", max_steps: int = 100_000) -> None:
        if backend not in ("libsumo", "traci"):
            raise ValueError(f"backend must be 'libsumo' or 'traci', got {backend!r}")
        self.x0 = initial_positions(ring)  # validates the ring
        if len(fleet.ids) != ring.n_vehicles:
            raise ValueError(f"fleet has {len(fleet.ids)} vehicles, ring expects {ring.n_vehicles}")
        self.ring = ring
        self.fleet = fleet
        self.backend = backend
        self.max_steps = max_steps
        self._sim = None
        self._tmp: tempfile.TemporaryDirectory | None = None
        self._lane_offset = dict(zip(EDGES, edge_offsets(ring)))
        self.state: RingState | None = None
        self.sumo_collisions = 0

    # -- life cycle ---------------------------------------------------------------------------------------------
    def __enter__(self) -> SumoRing:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        global _live_libsumo
        if self._sim is not None:
            self._sim.close()
            self._sim = None
        if _live_libsumo is self:
            _live_libsumo = None
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def _start(self) -> None:
        global _live_libsumo
        if self.backend == "libsumo":
            if _live_libsumo is not None and _live_libsumo is not self:
                raise SimulatorBusyError(
                    "a libsumo simulation is already live in this process; close it first or run the second "
                    "ring in another process (libsumo holds one simulation per process)"
                )
            import libsumo as sim
        else:
            import traci as sim
        self.close()
        self._tmp = tempfile.TemporaryDirectory(prefix="carl_ring_")
        net = write_network(self.ring, Path(self._tmp.name))
        sim.start(sumo_command(net, self.ring))
        if self.backend == "libsumo":
            _live_libsumo = self
        self._sim = sim

    def reset(self) -> RingState:
        """(Re)start SUMO and place the fleet evenly spaced at the initial speed; returns the state at step 0."""
        self._start()
        sim, ring = self._sim, self.ring
        sim.vehicletype.copy("DEFAULT_VEHTYPE", "car")
        for setter, value in (
            (sim.vehicletype.setLength, ring.vehicle_length_m),
            (sim.vehicletype.setMinGap, 0.0),
            (sim.vehicletype.setMaxSpeed, ring.speed_limit_mps),
            (sim.vehicletype.setSpeedFactor, 1.0),
            (sim.vehicletype.setSpeedDeviation, 0.0),
        ):
            setter("car", value)
        sim.vehicletype.setEmissionClass("car", EMISSION_CLASS)
        laps = self._laps_needed()
        for i, edge in enumerate(EDGES):
            sim.route.add(f"from_{edge}", list(EDGES[i:] + EDGES[:i]) * laps)
        for vid, edge, lane_pos in zip(self.fleet.ids, *sumo_placement(self.x0, ring)):
            sim.vehicle.add(
                vid,
                f"from_{EDGES[edge]}",
                "car",
                depart="now",
                departPos=repr(float(lane_pos)),
                departSpeed=repr(float(ring.initial_speed_mps)),
            )
            sim.vehicle.setSpeedMode(vid, 0)
        sim.simulationStep()
        if sim.vehicle.getIDCount() != ring.n_vehicles:
            raise RuntimeError(f"SUMO inserted {sim.vehicle.getIDCount()} of {ring.n_vehicles} vehicles")
        tc = sim.constants
        self._vars = (tc.VAR_ROAD_ID, tc.VAR_LANEPOSITION, tc.VAR_SPEED, tc.VAR_FUELCONSUMPTION)
        for vid in self.fleet.ids:
            sim.vehicle.subscribe(vid, self._vars)
        sim.simulationStep(sim.simulation.getTime())  # fills the subscriptions without moving anything
        self.state = self._read(0, None)
        self.sumo_collisions = 0
        return self.state

    def _laps_needed(self) -> int:
        # Routes are finite: give every vehicle enough laps for max_steps at the speed limit.
        distance = self.max_steps * self.ring.step_s * self.ring.speed_limit_mps
        return int(math.ceil(distance / self.ring.length_m)) + 2

    # -- stepping -----------------------------------------------------------------------------------------------
    def _read(self, step: int, previous: RingState | None) -> RingState:
        res = self._sim.vehicle.getAllSubscriptionResults()
        road, lanepos, speed, fuel = self._vars
        offset = self._lane_offset
        pos, speeds, fuel_mg = np.array(
            [(offset[r[road]] + r[lanepos], r[speed], r[fuel]) for r in map(res.__getitem__, self.fleet.ids)]
        ).T.copy()  # one array built, then three contiguous rows
        reference = self.x0 if previous is None else previous.travelled
        travelled = travelled_from_lanes(reference, pos, self.ring)
        return RingState(step=step, travelled=travelled, speed=speeds, fuel_mg_per_s=fuel_mg)

    def step(self, accel: np.ndarray) -> RingState:
        """Apply accelerations for one step (v_next = clip(v + a dt, 0, v_max)) and return the new state."""
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        v_next = next_speed(self.state.speed, accel, self.ring)
        set_speed = self._sim.vehicle.setSpeed
        for vid, v in zip(self.fleet.ids, v_next.tolist()):
            set_speed(vid, v)
        self._sim.simulationStep()
        self.sumo_collisions += self._sim.simulation.getCollidingVehiclesNumber()
        self.state = self._read(self.state.step + 1, self.state)
        return self.state
