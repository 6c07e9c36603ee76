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


def rv_headways(tasks, rollout_dir: Path, window: tuple[int, int]) -> pd.DataFrame:
    """Median gap (m) and median time headway (s, gap / speed for moving RVs) of the RVs over the metric window,
    per method and penetration, pooled over seeds; tasks without RVs or a trajectory file are left out."""
    import pyarrow.parquet as pq

    pooled: dict[tuple[str, float], tuple[list, list]] = {}
    for task in tasks:
        path = task.folder(rollout_dir) / "trajectory.parquet"
        if task.penetration == 0 or not path.is_file():
            continue
        t = pq.read_table(
            path,
            columns=["step", "kind", "gap_m", "speed_mps"],
            filters=[("kind", "=", "rv"), ("step", ">=", window[0]), ("step", "<", window[1])],
        )
        gap, speed = t["gap_m"].to_numpy(), t["speed_mps"].to_numpy()
        moving = speed > 0.5
        gaps, headways = pooled.setdefault((task.method, task.penetration), ([], []))
        gaps.append(gap)
        headways.append(gap[moving] / speed[moving])
    rows = {
        key: {
            "median_gap_m": float(np.median(np.concatenate(gaps))),
            "median_time_headway_s": float(np.median(np.concatenate(headways)))
            if sum(map(len, headways))
            else float("nan"),
        }
        for key, (gaps, headways) in pooled.items()
    }
    columns = ["median_gap_m", "median_time_headway_s"]
    if not rows:
        return pd.DataFrame(columns=columns)
    index = pd.MultiIndex.from_tuples(list(rows), names=["method", "penetration"])
    return pd.DataFrame(list(rows.values()), index=index, columns=columns).sort_index()


STANDSTILL_SPEED_SHARE = 0.25
"""RVs whose ring's mean speed falls below this share of IDM*'s are flagged as nearly standing still."""


def driving_flags(mean_speed: pd.Series, headways: pd.DataFrame, idm_speed: float, zone_m: float) -> dict:
    """What is implausible about each (method, penetration)'s RVs, as {(method, penetration): [reasons]}.

    ``mean_speed``: the ring's mean speed per (method, penetration); ``headways``: :func:`rv_headways`.
    """
    flags: dict = {}
    for key, v in mean_speed.items():
        if key[0] != "idm" and v < STANDSTILL_SPEED_SHARE * idm_speed:
            flags.setdefault(key, []).append(f"ring nearly stands still ({v:.2f} m/s)")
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
