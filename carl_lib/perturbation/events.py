"""Discrete acceleration events of real car-following, and the perturbation model derived from them.

An *event* is a maximal run of consecutive samples of one vehicle whose acceleration has the same sign and a
magnitude of at least ``threshold``; two events of the same sign separated by at most ``merge_gap_s`` of
sub-threshold samples are merged into one. Its intensity is the mean |a| over the event, its duration the time
from its first to its last sample plus one sample step. Frequency is events per vehicle per 6 minutes of that
vehicle's car-following time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from carl_lib.config import PerturbationConfig


@dataclass(frozen=True)
class EventRule:
    threshold_mps2: float = 0.5
    merge_gap_s: float = 0.2
    step_s: float = 0.04


def segment_events(accel: np.ndarray, rule: EventRule) -> list[tuple[int, int, int]]:
    """Events of one contiguous acceleration series as (first index, last index, sign)."""
    accel = np.asarray(accel, dtype=float)
    sign = np.where(accel >= rule.threshold_mps2, 1, np.where(accel <= -rule.threshold_mps2, -1, 0))
    events: list[list[int]] = []
    max_gap = int(round(rule.merge_gap_s / rule.step_s))
    i, n = 0, len(accel)
    while i < n:
        if sign[i] == 0:
            i += 1
            continue
        j = i
        while j + 1 < n and sign[j + 1] == sign[i]:
            j += 1
        if events and events[-1][2] == sign[i] and i - events[-1][1] - 1 <= max_gap:
            events[-1][1] = j  # merge across a short sub-threshold gap
        else:
            events.append([i, j, int(sign[i])])
        i = j + 1
    return [tuple(e) for e in events]


def event_table(samples: pd.DataFrame, rule: EventRule) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Events of every vehicle's contiguous stretches, and per-vehicle car-following time and counts.

    ``samples`` has the columns of the car-following filter's output.
    """
    rows, per_vehicle = [], []
    df = samples.sort_values(["vehicle_id", "time_s"], kind="stable")
    for vid, g in df.groupby("vehicle_id", sort=False):
        t = g.time_s.to_numpy()
        a = g.accel_mps2.to_numpy()
        breaks = np.flatnonzero(np.diff(t) > 1.5 * rule.step_s) + 1
        n_events = 0
        for seg in np.split(np.arange(len(t)), breaks):
            for first, last, sign in segment_events(a[seg], rule):
                piece = a[seg][first : last + 1]
                rows.append(
                    {
                        "vehicle_id": vid,
                        "sign": sign,
                        "intensity_mps2": float(np.abs(piece).mean()),
                        "peak_mps2": float(np.abs(piece).max()),
                        "duration_s": (last - first + 1) * rule.step_s,
                    }
                )
                n_events += 1
        per_vehicle.append({"vehicle_id": vid, "following_s": len(t) * rule.step_s, "n_events": n_events})
    events = pd.DataFrame(rows, columns=["vehicle_id", "sign", "intensity_mps2", "peak_mps2", "duration_s"])
    vehicles = pd.DataFrame(per_vehicle)
    return events, vehicles


def frequency_per_6min(vehicles: pd.DataFrame, min_following_s: float = 60.0) -> pd.Series:
    """Events per 6 minutes of each vehicle followed for at least ``min_following_s``."""
    v = vehicles[vehicles.following_s >= min_following_s].set_index("vehicle_id")
    return (v.n_events / v.following_s * 360.0).rename("per_6min")


def perturbation_model(
    events: pd.DataFrame, frequency: pd.Series, quantiles: tuple[float, float], *, synthetic: bool
) -> dict:
    """tau_min, tau_max and the frequency range from the observed quantiles, and the correlations.

    ``synthetic`` says whether the events come from the synthetic stand-in day: ring runs use the ranges of
    stand-in data only when ``perturbation.data_ranges`` says "always" (:mod:`carl_lib.perturbation.hybrid`)."""
    lo, hi = quantiles
    per_vehicle = events.groupby("vehicle_id").intensity_mps2.mean()
    joined = pd.concat([per_vehicle, frequency], axis=1, join="inner")
    return {
        "tau_min_s": float(events.duration_s.quantile(lo)),
        "tau_max_s": float(events.duration_s.quantile(hi)),
        "frequency_min_per_6min": float(frequency.quantile(lo)),
        "frequency_max_per_6min": float(frequency.quantile(hi)),
        "corr_intensity_duration": float(events.intensity_mps2.corr(events.duration_s, method="spearman")),
        "corr_intensity_frequency": float(joined.intensity_mps2.corr(joined.per_6min, method="spearman")),
        "n_events": int(len(events)),
        "n_vehicles": int(len(frequency)),
        "source": "SYNTHETIC stand-in data" if synthetic else "I-24 MOTION data",
        "synthetic": bool(synthetic),
    }


def default_model(cfg: PerturbationConfig) -> dict:
    """The model ring runs use when no data were analysed: the profile's values (facts §3)."""
    return {
        "tau_min_s": cfg.tau_min_s,
        "tau_max_s": cfg.tau_max_s,
        "frequency_min_per_6min": float(cfg.frequency_range[0]),
        "frequency_max_per_6min": float(cfg.frequency_range[1]),
        "source": "profile defaults (facts §3)",
    }
