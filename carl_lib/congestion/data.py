"""Training data of the congestion-stage classifier, collected on SUMO rings (facts §5).

Each run: 22 IDM HVs with noise on a ring of one length, starting at rest; the last vehicle plays the RV that
observes its sensing zone, driving IDM too except in the brake windows. Every step gives one zone input and its
label. The dataset pairs the input at t with the label at t + offset within the same run (never across runs),
then balances transition / non-transition pairs across the classes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from carl_lib.config import Config
from carl_lib.congestion.zones import NO_VEHICLE, zone_features
from carl_lib.parallel import process_pool
from carl_lib.sim.control import FleetController
from carl_lib.sim.ring import make_fleet, neighbourhood


@dataclass(frozen=True)
class Run:
    """One run's zone inputs X (T, 2 * max_rows) and labels y (T,)."""

    length_m: float
    seed: int
    X: np.ndarray
    y: np.ndarray


def collect_run(cfg: Config, length_m: float, seed: int) -> Run:
    """Simulate one data-collection run in SUMO and return its zone inputs and labels."""
    from carl_lib.sim.sumo_ring import SumoRing

    c = cfg.congestion
    run_cfg = cfg.replace(ring={"length_m": length_m})
    ring = run_cfg.ring
    fleet = make_fleet(ring.n_vehicles, 0.0, "idm")
    rng = np.random.default_rng([cfg.seed, seed, int(round(length_m * 1000))])
    ctrl = FleetController(run_cfg, fleet, rng)
    observer = ring.n_vehicles - 1
    braking = np.zeros(c.steps_per_run, dtype=bool)
    for lo, hi in c.brake_windows_steps:
        braking[lo:hi] = True
    travelled = np.zeros((c.steps_per_run, ring.n_vehicles))
    speed = np.zeros_like(travelled)
    with SumoRing(ring, fleet, max_steps=c.steps_per_run + 1) as sim:
        state = sim.reset()
        for step in range(c.steps_per_run):
            travelled[step], speed[step] = state.travelled, state.speed
            accel, _ = ctrl.accelerations(step, neighbourhood(state, ring))
            if braking[step]:
                accel[observer] = c.brake_mps2
            state = sim.step(accel)
    ahead = travelled[:, :observer] + length_m - travelled[:, observer : observer + 1]
    X, y = zone_features(ahead, speed[:, :observer], speed[:, observer], c)
    return Run(length_m, seed, X, y)


def _collect(args: tuple[dict, float, int]) -> Run:
    from carl_lib.config import from_dict

    cfg_dict, length, seed = args
    return collect_run(from_dict(cfg_dict), length, seed)


def training_seeds(c) -> range:
    """The runs' seeds per ring length of the training data (training and validation split)."""
    return range(c.runs_per_length)


def test_seeds(c) -> range:
    """The runs' seeds per ring length of the held-out test set: after the training data's, never among them."""
    return range(c.runs_per_length, c.runs_per_length + c.test_runs_per_length)


def collect(cfg: Config, progress: bool = True, seeds: range | None = None) -> list[Run]:
    """Every (ring length, run) of the profile (``seeds``: the runs per length, default :func:`training_seeds`),
    in parallel worker processes (one SUMO each), in a fixed order."""
    from carl_lib.progress import progress_bar as tqdm

    c = cfg.congestion
    seeds = training_seeds(c) if seeds is None else seeds
    jobs = [(cfg.to_dict(), length, k) for length in c.ring_lengths_m for k in seeds]
    with process_pool(min(c.workers, len(jobs))) as pool:
        return list(tqdm(pool.map(_collect, jobs), total=len(jobs), desc="CSC runs", disable=not progress))


@dataclass(frozen=True)
class Pairs:
    """Input at t, label at t and label at t + offset, and the run each pair came from."""

    X: np.ndarray
    current: np.ndarray
    future: np.ndarray
    run: np.ndarray

    @property
    def transition(self) -> np.ndarray:
        return self.current != self.future


def make_pairs(runs: list[Run], offset: int) -> Pairs:
    """Pairs (X_t, y_t, y_{t+offset}) inside each run: no pair spans two runs."""
    parts = [(r.X[:-offset], r.y[:-offset], r.y[offset:], np.full(len(r.y) - offset, i)) for i, r in enumerate(runs)]
    X, cur, fut, run = (np.concatenate(p) for p in zip(*parts))
    return Pairs(X, cur, fut, run)


def counts_table(pairs: Pairs, n_classes: int = 6) -> np.ndarray:
    """Counts of (non-transition, transition) x future label, shape (2, n_classes)."""
    out = np.zeros((2, n_classes), dtype=int)
    np.add.at(out, (pairs.transition.astype(int), pairs.future), 1)
    return out


def synthetic_no_vehicle(rng: np.random.Generator, n: int, cfg: Config) -> np.ndarray:
    """Zone inputs of an RV alone in its zone: its own row (0, speed) with speeds across the ring's range."""
    c = cfg.congestion
    X = np.full((n, 2 * c.max_rows), -1.0)
    X[:, 0] = 0.0
    X[:, 1] = rng.uniform(0.0, cfg.ring.speed_limit_mps / c.speed_scale_mps, size=n)
    return X


def balance(pairs: Pairs, cfg: Config, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, dict]:
    """A balanced dataset: the same count from every (transition, future label) cell.

    The count is the smallest cell among the labels Leaving..Undefined. Pairs whose current stage is No vehicle
    but whose future is not are dropped (nothing in an empty zone predicts what comes), and the No vehicle cells
    are filled up to the count with synthetic no-leader inputs where real ones run short.
    """
    keep = ~((pairs.current == NO_VEHICLE) & (pairs.future != NO_VEHICLE))
    kept = Pairs(pairs.X[keep], pairs.current[keep], pairs.future[keep], pairs.run[keep])
    table = counts_table(kept)
    per_cell = int(table[:, :NO_VEHICLE].min())
    if per_cell == 0:
        raise ValueError(f"a class never occurs in the collected data (counts {table.tolist()}); collect more runs")
    chosen, synthetic = [], 0
    for transition in (0, 1):
        for label in range(NO_VEHICLE + 1):
            idx = np.flatnonzero((kept.transition == bool(transition)) & (kept.future == label))
            take = rng.choice(idx, size=min(per_cell, len(idx)), replace=False)
            chosen.append(np.sort(take))
            if label == NO_VEHICLE:
                synthetic += per_cell - len(take)
    idx = np.concatenate(chosen)
    X = np.concatenate([kept.X[idx], synthetic_no_vehicle(rng, synthetic, cfg)])
    y = np.concatenate([kept.future[idx], np.full(synthetic, NO_VEHICLE)])
    info = {
        "per_cell": per_cell,
        "synthetic_no_vehicle": synthetic,
        "dropped_no_vehicle_transitions": int((~keep).sum()),
        "counts_before": table.tolist(),
    }
    return X, y, info
