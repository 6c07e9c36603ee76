"""Beyond the paper (notebook 08): every method over penetration x density, and where it starts to stabilise the ring.

Density is set by the ring's length with the profile's vehicle count (22 vehicles: 70, 85 and 100 veh/km are
rings of 314.3, 258.8 and 220 m). Each density's rollouts form one grid under ``<out>/d<density>/``, resumable
like Table II's. A ring's *wave amplitude* is the across-vehicle speed standard deviation averaged over the
metric window; it counts as stabilised when that is at most ``sweep.stable_fraction`` of the IDM ring's at the
same density while it keeps moving (mean speed at least ``sweep.moving_fraction`` of the IDM ring's) and its RVs
drive plausibly (Table II's driving checks, :func:`sweep_flags`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from carl_lib.config import Config
from carl_lib.evaluation.driving_checks import driving_flags, rv_headways, stalled
from carl_lib.evaluation.grid import Grid, Task, grid_tasks, load_metrics, run_grids
from carl_lib.evaluation.metric_registry import table_metrics


def sweep_metrics() -> list[str]:
    """The sweep's columns: Table II's metrics (the registry's), the mean speed and the wave amplitude."""
    return [metric.name for metric in table_metrics()] + ["mean_speed_mps", "wave_amplitude_mps"]


def ring_length_m(n_vehicles: int, density_veh_per_km: float) -> float:
    """The ring length that puts ``n_vehicles`` at ``density_veh_per_km``."""
    if density_veh_per_km <= 0:
        raise ValueError(f"density must be positive, got {density_veh_per_km}")
    return n_vehicles / density_veh_per_km * 1000.0


def density_config(cfg: Config, density_veh_per_km: float) -> Config:
    """``cfg`` on the ring of that density, its rollouts on the sweep's backend with the RVs' rows of the metric
    window as trajectories (the driving checks read their gaps; the metrics keep the speed series the wave amplitude
    needs)."""
    length = ring_length_m(cfg.ring.n_vehicles, density_veh_per_km)
    return cfg.replace(ring={"length_m": length}, rollout={"backend": cfg.sweep.backend, "trajectory": "rv_window"})


def sweep_tasks(cfg: Config) -> list[Task]:
    """The IDM ring (penetration 0), every classical method at every positive penetration, and every RL method at
    the penetrations its policies were trained for."""
    s = cfg.sweep
    positive = [p for p in s.penetrations if p > 0]
    trained = [p for p in positive if any(abs(p - q) < 1e-9 for q in cfg.rollout.penetrations)]
    seeds = range(s.n_seeds)
    return (
        grid_tasks(["idm"], [0.0], seeds)
        + grid_tasks(s.methods, positive, seeds)
        + (grid_tasks(s.rl_methods, trained, seeds) if trained else [])
    )


def density_folder(out: Path, density_veh_per_km: float) -> Path:
    return Path(out) / f"d{density_veh_per_km:g}"


def run_sweep(cfg: Config, out: Path, workers: int | None = None, progress: bool = True) -> dict:
    """Every density's grid, in one pool; returns the timing of each, by density."""
    tasks, densities = sweep_tasks(cfg), cfg.sweep.densities_veh_per_km
    grids = [Grid(density_config(cfg, d), tasks, density_folder(out, d)) for d in densities]
    return dict(zip(densities, run_grids(grids, workers=workers, progress=progress)))


def wave_amplitude(metrics: dict) -> float:
    """Mean across-vehicle speed standard deviation over the metric window (from the 1 s speed series)."""
    series = metrics["speed_series"]
    step = np.asarray(series["step"])
    inside = (step >= metrics["window"]["start_step"]) & (step < metrics["window"]["end_step"])
    return float(np.mean(np.asarray(series["std_mps"])[inside]))


def sweep_table(cfg: Config, out: Path) -> pd.DataFrame:
    """One row per method, penetration and density: the seeds' means of the metrics and the wave amplitude, and
    whether the ring counts as stabilised."""
    rows = []
    tasks = sweep_tasks(cfg)
    metrics = sweep_metrics()
    for d in cfg.sweep.densities_veh_per_km:
        for task, m in zip(tasks, load_metrics(tasks, density_folder(out, d))):
            values = {k: m[k] for k in metrics if k in m}
            if values.get("ttc_s") is None:  # metrics.json stores an infinite TTC (nobody ever closed in) as null
                values["ttc_s"] = np.inf
            rows.append(
                {
                    "method": task.method,
                    "penetration": task.penetration,
                    "density_veh_per_km": d,
                    "seed": task.seed,
                    **values,
                    "wave_amplitude_mps": wave_amplitude(m),
                }
            )
    per_seed = pd.DataFrame(rows)
    per_seed["ttc_infinite"] = np.isinf(per_seed.ttc_s)
    finite = per_seed.assign(ttc_s=per_seed.ttc_s.where(~per_seed.ttc_infinite))
    keys = ["method", "penetration", "density_veh_per_km"]
    table = finite.groupby(keys, as_index=False)[metrics].mean()  # TTC: the mean of the finite ones
    table["ttc_infinite_seeds"] = per_seed.groupby(keys).ttc_infinite.sum().to_numpy()
    idm = table[table.method == "idm"].set_index("density_veh_per_km")
    calm = table.wave_amplitude_mps <= cfg.sweep.stable_fraction * table.density_veh_per_km.map(
        idm["wave_amplitude_mps"]
    )
    table["driving_flags"] = sweep_flags(cfg, out, table, tasks)
    table["stabilised"] = calm & ~stalled(table, cfg.sweep.moving_fraction) & (table.driving_flags == "")
    return table


def sweep_flags(cfg: Config, out: Path, table: pd.DataFrame, tasks: list[Task]) -> pd.Series:
    """Each row's driving flags, as Table II's (:func:`~carl_lib.evaluation.driving_checks.driving_flags`: a
    stalled ring, RVs beyond the sensing zone or bumper to bumper), against the IDM ring of its density; the reasons
    joined by "; ", "" for plausible driving. A flagged ring never counts as stabilised."""
    window = (cfg.rollout.window_start_step, cfg.rollout.window_end_step)
    reasons = pd.Series("", index=table.index)
    for d in cfg.sweep.densities_veh_per_km:
        at = table[table.density_veh_per_km == d].set_index(["method", "penetration"])
        idm = at.loc[("idm", 0.0)]
        headways = rv_headways(tasks, density_folder(out, d), window)
        flags = driving_flags(
            at.mean_speed_mps,
            headways,
            idm.mean_speed_mps,
            cfg.congestion.zone_m,
            at.throughput_vph,
            idm.throughput_vph,
        )
        for (method, penetration), said in flags.items():
            row = (table.density_veh_per_km == d) & (table.method == method) & (table.penetration == penetration)
            reasons[row] = "; ".join(said)
    return reasons


def stabilising_penetration(table: pd.DataFrame, method: str, density: float) -> float | None:
    """The smallest swept penetration from which on ``method`` keeps the ring stabilised (None: it never does)."""
    rows = table[(table.method == method) & (table.density_veh_per_km == density)].sort_values("penetration")
    onset = None
    for p, ok in zip(rows.penetration, rows.stabilised):
        if ok and onset is None:
            onset = float(p)
        elif not ok:
            onset = None
    return onset


def onsets(table: pd.DataFrame) -> dict[str, dict[str, float | None]]:
    """:func:`stabilising_penetration` of every RV method at every density (keys: method, then density)."""
    methods = [m for m in dict.fromkeys(table.method) if m != "idm"]
    densities = sorted(set(table.density_veh_per_km))
    return {m: {f"{d:g}": stabilising_penetration(table, m, d) for d in densities} for m in methods}
