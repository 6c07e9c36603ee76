"""The original CARL notebook's car-following filter, reproduced for comparison (facts §7, i24_motion.md §2.3).

Kept on purpose, because they shape the original's numbers: coarse classes 0/1 only, before the leader search;
the tenths-digit "resampling" (alternating 0.08/0.12 s steps); its y bands (whole vehicles dropped outside
them); the "leader" on the side of decreasing travel (the vehicle behind, in both directions); centre-to-centre
headway; signed velocity and acceleration from raw differences; |v| > 3.125 m/s, headway <= 124 m, and a 5 s
total of time steps per leader id (not a consecutive run). Not reproduced: the overwrite that kept only the
last 4,495 vehicles of the original's output file. This mode holds the day in memory: for comparisons on
stand-in or excerpt files, not for a whole real day.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from carl_lib.i24 import FEET_TO_M
from carl_lib.i24.cf_filter import NoSamplesError
from carl_lib.i24.reader import flatten, iter_chunks

WB_EDGES_FT = (2.0, 16.0, 29.0, 42.0, 55.0)
EB_EDGES_FT = (8.0, 21.0, 34.0, 47.0, 60.0)  # on -y
SEARCH_FT = 492.126  # 150 m
MIN_SPEED_MPS = 3.125
MAX_HEADWAY_M = 124.0
MIN_LEADER_TOTAL_S = 5.0


def compat_filter(path: Path) -> tuple[pd.DataFrame, dict]:
    """The original pipeline on a day file: samples (columns as the corrected filter's) and stage counts."""
    chunks, synthetic = [], 0
    for docs in iter_chunks(Path(path)):
        synthetic += sum(bool(d.get("synthetic", False)) for d in docs)
        chunks.append(flatten(docs))
    df = pd.DataFrame(
        {
            k: np.concatenate([getattr(c, k) for c in chunks])
            for k in ("vehicle_id", "timestamp", "x_ft", "y_ft", "direction", "vehicle_class")
        }
    )
    lengths_m = {v: n * FEET_TO_M for c in chunks for v, n in zip(c.vehicle_id, c.length_ft)}
    counts = {"synthetic_documents": synthetic, "points": len(df)}
    df = df[df.vehicle_class.isin([0, 1])]
    counts["classes_0_1"] = len(df)
    if df.empty:
        raise NoSamplesError("no car-following samples: no sedan or midsize car (coarse class 0 or 1) in the file")
    df = df.sort_values(["vehicle_id", "timestamp"], kind="stable")
    tenths = np.floor(df.timestamp.to_numpy() * 10).astype(np.int64) % 10
    first = np.r_[True, df.vehicle_id.to_numpy()[1:] != df.vehicle_id.to_numpy()[:-1]]
    df = df[first | np.r_[True, tenths[1:] != tenths[:-1]]]
    counts["resampled"] = len(df)
    west = df.direction == -1
    yy = np.where(west, df.y_ft, -df.y_ft)
    lo, hi = np.where(west, 2.0, 8.0), np.where(west, 54.0, 60.0)
    bad_ids = set(df.vehicle_id[(yy < lo) | (yy > hi)])
    df = df[~df.vehicle_id.isin(bad_ids)].copy()
    yy = np.where(df.direction == -1, df.y_ft, -df.y_ft)
    df["lane"] = np.where(df.direction == -1, np.searchsorted(WB_EDGES_FT, yy), np.searchsorted(EB_EDGES_FT, yy))
    counts["in_bands"] = len(df)
    if df.empty:
        raise NoSamplesError("no car-following samples: no sedan or midsize car inside the original's y bands")
    # leader: nearest within 150 m with x < x_ego (eastbound) or x > x_ego (westbound) at the same t
    df = df.sort_values(["direction", "lane", "timestamp", "x_ft"], kind="stable").reset_index(drop=True)
    key = df[["direction", "lane", "timestamp"]].to_numpy()
    x, ids = df.x_ft.to_numpy(), df.vehicle_id.to_numpy()
    same_prev = np.r_[False, (key[1:] == key[:-1]).all(axis=1)]
    same_next = np.r_[(key[1:] == key[:-1]).all(axis=1), False]
    prev_i, next_i = np.arange(len(df)) - 1, np.minimum(np.arange(len(df)) + 1, len(df) - 1)
    east = df.direction.to_numpy() == 1
    has = np.where(east, same_prev, same_next)
    lead = np.where(east, prev_i, next_i)
    dx = np.abs(x[lead] - x)
    has &= dx <= SEARCH_FT
    df["leader_id"] = np.where(has, ids[lead], None)
    df["headway_m"] = np.where(has, dx * FEET_TO_M, np.nan)
    df = df[has].copy()
    counts["with_leader"] = len(df)
    if df.empty:
        raise NoSamplesError("no car-following samples: no leader-follower pairs (no two cars in one band at one time)")
    df["x_m"] = df.x_ft * FEET_TO_M
    df = df.sort_values(["vehicle_id", "timestamp"], kind="stable")
    g = df.groupby("vehicle_id", sort=False)
    dt = g.timestamp.diff()
    df["v"] = g.x_m.diff() / dt
    df["a"] = df.groupby("vehicle_id", sort=False).v.diff() / dt
    df["dt"] = dt
    leader_x = df.x_m + df.headway_m * df.direction
    pair = df.groupby(["vehicle_id", "leader_id"], sort=False)
    df["leader_v"] = leader_x.groupby([df.vehicle_id, df.leader_id]).diff() / pair.timestamp.diff()
    df = df.dropna(subset=["v", "a"])
    counts["with_kinematics"] = len(df)
    df = df[df.v.abs() > MIN_SPEED_MPS]
    counts["above_min_speed"] = len(df)
    df = df[df.headway_m <= MAX_HEADWAY_M]
    counts["below_max_headway"] = len(df)
    total = df[df.dt > 0].groupby("leader_id").dt.sum()
    df = df[df.leader_id.isin(total.index[total >= MIN_LEADER_TOTAL_S])]
    counts["samples"] = len(df)
    if df.empty:
        raise NoSamplesError("no car-following samples: every pair failed the speed, headway or 5 s-per-leader test")
    out = pd.DataFrame(
        {
            "vehicle_id": df.vehicle_id.astype(str),
            "leader_id": df.leader_id.astype(str),
            "time_s": df.timestamp,
            "ego_speed_mps": df.v,
            "leader_speed_mps": df.leader_v,
            "space_headway_m": df.headway_m,  # the original's centre-to-centre distance
            "space_gap_m": df.headway_m - df.leader_id.map(lengths_m).to_numpy(),
            "accel_mps2": df.a,
            "lane": df.lane.astype(np.int8),
            "direction": df.direction.astype(np.int8),
        }
    ).reset_index(drop=True)
    return out, counts
