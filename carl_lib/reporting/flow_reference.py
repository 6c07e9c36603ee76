"""Table II's metrics on FLOW's own runs (the authors' environment code over SUMO 1.28; ``tests/data/flow_reference``),
by the suite's metric code: the column FLOW in ``figures/table2_compare.*``.

Only the IDM* ring has per-vehicle trajectories of every seed (three); its TTC and DRAC are vehicle 0's worst case
(the original's scope), the DRAC without the factor 2 (the original's), throughput from lap counts, fuel economy by
SUMO's HBEFA3 (:mod:`carl_lib.sim.fuel`) on FLOW's speeds, with each step's acceleration from two of them, as
SUMO evaluates it. The RL runs have per-vehicle data for one seed each, and Wu's seed 0 is the one the original's
shock loop broke (three vehicles left braking), so they give no row.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from carl_lib.config import REPO_ROOT, Config, load_profile
from carl_lib.evaluation import metrics as m
from carl_lib.sim.fuel import hbefa3_fuel_mg_per_s

FLOW_REFERENCE = REPO_ROOT / "tests" / "data" / "flow_reference"
"""The derived tables and arrays of FLOW's runs that ship (``derive.py`` there makes them from the raw runs)."""
SEEDS = (0, 1, 2)
PROFILE = "original_head"
"""The profile whose set-up FLOW's runs are: its clock, DRAC factor and petrol density score them."""


def unwrapped(x: np.ndarray, length_m: float) -> np.ndarray:
    """Distance travelled from ring positions that wrap at ``length_m``."""
    step = np.diff(x, axis=0)
    return np.vstack([x[:1], x[:1] + np.cumsum(np.where(step < -length_m / 2, step + length_m, step), axis=0)])


def idm_metrics(seed: int, folder: Path = FLOW_REFERENCE, cfg: Config | None = None) -> dict[str, float]:
    """Table II's metrics of FLOW's IDM* run ``seed`` over the metric window (rows 8000-11600), with the values of
    ``cfg`` (default: :data:`PROFILE`'s)."""
    cfg = cfg or load_profile(PROFILE)
    dt, density, factor = cfg.ring.step_s, cfg.metrics.petrol_density_g_per_l, cfg.metrics.drac_gap_factor
    d = np.load(folder / "idm_classic_window.npz")
    length = json.loads((folder / "flow_windows.json").read_text())["ring_length_m"]
    gap, v, lead = (d[f"s{seed}_{k}"].astype(float)[:, None] for k in ("gap0", "speed0", "leader_speed0"))
    travelled = unwrapped(d[f"s{seed}_x"].astype(float), length)
    speeds = d[f"s{seed}_v"].astype(float)  # one row more: the step into the window's first row
    fuel = hbefa3_fuel_mg_per_s(speeds[1:], np.diff(speeds, axis=0) / dt)
    return {
        "ttc_s": float(m.time_to_collision(gap, v, lead).min()),
        "drac_mps2": float(m.drac(gap, v, lead, factor).max()),
        "fuel_economy_mpg": float(np.nanmean(m.fuel_economy_mpg(travelled, fuel, dt, density))),
        "throughput_vph": m.throughput_vph(travelled, length, dt),
    }


def flow_table2(folder: Path = FLOW_REFERENCE) -> pd.DataFrame:
    """FLOW's Table II rows as a profile's exported Table II holds them (``<metric>_mean``, ``_std``, ``n_rollouts``):
    the IDM* row, over its three seeds."""
    cfg = load_profile(PROFILE)
    runs = [idm_metrics(s, folder, cfg) for s in SEEDS]
    row: dict = {"method": "idm", "penetration": 0.0, "n_rollouts": len(runs)}
    for key in runs[0]:
        values = [r[key] for r in runs]
        row[f"{key}_mean"], row[f"{key}_std"] = float(np.mean(values)), float(np.std(values))
    return pd.DataFrame([row])
