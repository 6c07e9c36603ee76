"""Safety and efficiency metrics of a rollout (paper §Experiments; the original's forms in facts §4).

Inputs are arrays of shape (steps, vehicles) over the metric window, ``gap`` bumper to bumper. A vehicle is
*closing* on its leader at a step when it is faster than the leader.
"""

from __future__ import annotations

import numpy as np

METRES_TO_MILES = 0.000621371
ML_TO_GALLONS = 0.000264172


def time_to_collision(gap: np.ndarray, speed: np.ndarray, leader_speed: np.ndarray) -> np.ndarray:
    """Worst (smallest) TTC = gap / closing speed of each vehicle over its closing steps; inf if it never closes.

    A non-positive gap (an overlap) gives TTC 0.
    """
    closing = speed - leader_speed
    with np.errstate(divide="ignore", invalid="ignore"):
        ttc = np.where(closing > 0, np.maximum(gap, 0.0) / closing, np.inf)
    return ttc.min(axis=0)


def drac(gap: np.ndarray, speed: np.ndarray, leader_speed: np.ndarray, gap_factor: float = 1.0) -> np.ndarray:
    """Worst (largest) deceleration rate to avoid a crash, closing speed^2 / (gap_factor * gap), per vehicle.

    0 for a vehicle that never closes; inf at an overlap. ``gap_factor`` 1 is the original code's form, 2 the
    textbook one.
    """
    closing = speed - leader_speed
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = np.where(closing > 0, closing**2 / (gap_factor * gap), 0.0)
    rate = np.where((closing > 0) & (gap <= 0), np.inf, rate)
    return rate.max(axis=0)


def fuel_economy_mpg(
    travelled: np.ndarray, fuel_mg_per_s: np.ndarray, step_s: float, petrol_density_g_per_l: float = 737.0
) -> np.ndarray:
    """Miles per gallon of each vehicle over the window.

    Row t of ``fuel_mg_per_s`` is the rate during the step that ends at row t, so the fuel of the distance
    travelled[-1] - travelled[0] is the sum of rows 1.. . Fuel mass converts to volume with the petrol density
    (737 g/l = 737 mg/ml).
    """
    miles = (travelled[-1] - travelled[0]) * METRES_TO_MILES
    gallons = fuel_mg_per_s[1:].sum(axis=0) * step_s / petrol_density_g_per_l * ML_TO_GALLONS
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(gallons > 0, miles / gallons, np.nan)


def lap_completions(travelled: np.ndarray, length_m: float) -> int:
    """Number of times any vehicle crossed the ring's origin between the first and last row."""
    laps = np.floor(travelled / length_m)
    return int((laps[-1] - laps[0]).sum())


def throughput_vph(travelled: np.ndarray, length_m: float, step_s: float) -> float:
    """Lap completions per hour over the window (the original's flow measure), vehicles/hour."""
    duration_s = (travelled.shape[0] - 1) * step_s
    return lap_completions(travelled, length_m) / duration_s * 3600.0


def mean_speed(speed: np.ndarray) -> float:
    """Mean over vehicles of each vehicle's window-mean speed."""
    return float(speed.mean())


def summarise(values: list[float | None]) -> tuple[float, float, int]:
    """Mean and standard deviation (ddof 0, as numpy and the original) of the finite values, and their count."""
    finite = np.array([v for v in values if v is not None and np.isfinite(v)], dtype=float)
    if finite.size == 0:
        return float("nan"), float("nan"), 0
    return float(finite.mean()), float(finite.std()), int(finite.size)
