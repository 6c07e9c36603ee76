"""Plausibility of the RVs' driving in evaluation rollouts: whether a metric reflects safe, smooth driving or a
behaviour the simulation allows but no road would (standing still, platooning bumper to bumper).

The safe-speed cap lets any vehicle follow 0.1 m behind its leader, so a policy can pack its RVs into a platoon
at time headways far below what drivers or ACC systems keep, and the HVs then get the room to go fast: throughput
and fuel economy rise for that reason. These checks read the RVs' gaps from the rollouts' trajectories.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

SHORT_TIME_HEADWAY_S = 0.5
"""RVs whose median time headway falls below this are flagged (drivers and ACC keep roughly 1-2 s)."""


def _rv_window(task, rollout_dir: Path, window: tuple[int, int]) -> tuple[np.ndarray, np.ndarray] | None:
    """The RVs' gaps over the metric window of one rollout and their time headways (gap / speed, moving RVs
    only); None for a rollout without RVs or a trajectory file."""
    import pyarrow.parquet as pq

    path = task.folder(rollout_dir) / "trajectory.parquet"
    if task.penetration == 0 or not path.is_file():
        return None
    t = pq.read_table(
        path,
        columns=["step", "kind", "gap_m", "speed_mps"],
        filters=[("kind", "=", "rv"), ("step", ">=", window[0]), ("step", "<", window[1])],
    )
    gap, speed = t["gap_m"].to_numpy(), t["speed_mps"].to_numpy()
    moving = speed > 0.5
    return gap, gap[moving] / speed[moving]


HEADWAY_COLUMNS = ["median_gap_m", "median_time_headway_s"]


def _medians(gaps: list, headways: list) -> dict:
    return {
        "median_gap_m": float(np.median(np.concatenate(gaps))),
        "median_time_headway_s": float(np.median(np.concatenate(headways)))
        if sum(map(len, headways))
        else float("nan"),
    }


def rv_headways(tasks, rollout_dir: Path, window: tuple[int, int], by_seed: bool = False) -> pd.DataFrame:
    """Median gap (m) and median time headway (s, gap / speed for moving RVs) of the RVs over the metric window,
    per method and penetration, pooled over seeds (``by_seed``: per method, penetration and seed); tasks without
    RVs or a trajectory file are left out."""
    pooled: dict[tuple, tuple[list, list]] = {}
    for task in tasks:
        arrays = _rv_window(task, rollout_dir, window)
        if arrays is None:
            continue
        key = (task.method, task.penetration, task.seed) if by_seed else (task.method, task.penetration)
        gaps, headways = pooled.setdefault(key, ([], []))
        gaps.append(arrays[0])
        headways.append(arrays[1])
    rows = {key: _medians(gaps, headways) for key, (gaps, headways) in pooled.items()}
    names = ["method", "penetration", "seed"] if by_seed else ["method", "penetration"]
    if not rows:
        return pd.DataFrame(columns=HEADWAY_COLUMNS, index=pd.MultiIndex.from_tuples([], names=names))
    index = pd.MultiIndex.from_tuples(list(rows), names=names)
    return pd.DataFrame(list(rows.values()), index=index, columns=HEADWAY_COLUMNS).sort_index()


STALLED_SHARE = 0.5
"""A ring whose mean speed or throughput in the metric window falls below this share of the same profile's IDM*
ring is flagged as stalled: whatever its RVs' safety numbers say, they come from a ring held slow."""


def driving_flags(
    mean_speed: pd.Series,
    headways: pd.DataFrame,
    idm_speed: float,
    zone_m: float,
    throughput: pd.Series | None = None,
    idm_throughput: float | None = None,
) -> dict:
    """What is implausible about each (method, penetration)'s RVs, as {(method, penetration): [reasons]}.

    ``mean_speed`` (and ``throughput``): the ring's mean speed (throughput) per (method, penetration), means over
    seeds; ``idm_speed`` (``idm_throughput``): the IDM* ring's; ``headways``: :func:`rv_headways`.
    """
    flags: dict = {}
    for key, v in mean_speed.items():
        if key[0] == "idm":
            continue
        flow = throughput.get(key, np.nan) if throughput is not None else np.nan
        slow = v < STALLED_SHARE * idm_speed
        jammed = idm_throughput is not None and flow < STALLED_SHARE * idm_throughput
        if slow or jammed:
            said = f"mean speed {v:.2f} m/s against IDM*'s {idm_speed:.2f}"
            if idm_throughput is not None and np.isfinite(flow):
                said += f", throughput {flow:.0f} veh/h against {idm_throughput:.0f}"
            flags.setdefault(key, []).append(f"ring stalled, below half of IDM*'s ({said})")
    for key, row in headways.iterrows():
        if row.median_gap_m > zone_m:
            flags.setdefault(key, []).append(
                f"RVs hang back beyond the {zone_m:g} m sensing zone (median gap {row.median_gap_m:.0f} m)"
            )
        if row.median_time_headway_s < SHORT_TIME_HEADWAY_S:
            flags.setdefault(key, []).append(
                f"RVs platoon bumper to bumper (median time headway {row.median_time_headway_s:.2f} s)"
            )
    return flags


def stalled(table: pd.DataFrame, moving_fraction: float) -> pd.Series:
    """Rows whose ring moves slower than ``moving_fraction`` of the IDM ring's mean speed at the same density: calm
    because it barely moves, so never counted as stabilised."""
    idm_speed = table[table.method == "idm"].set_index("density_veh_per_km").mean_speed_mps
    return table.mean_speed_mps < moving_fraction * table.density_veh_per_km.map(idm_speed)
