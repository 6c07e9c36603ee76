"""SUMO's HBEFA3 fuel model for the class the suite uses (PC_G_EU4), in NumPy, for rings SUMO does not run.

Fuel in mg/s is (c0 + c1 a v + c2 a^2 v + c3 v + c4 v^2 + c5 v^3) / 3.6, floored at 0, with v the speed after
the step and a the step's acceleration (v_after - v_before) / dt, as SUMO evaluates it. The coefficients are
HBEFA3's PC_G_EU4 fuel row as SUMO tabulates it (src/utils/emissions/HelpersHBEFA3.cpp).

SUMO also switches the engine off while a rolling vehicle (v > 0.5 m/s) decelerates harder than it would by
coasting. That threshold is not part of HBEFA3's table: SUMO takes it from a linear fit in the vehicle's mass and
front surface (PollutantsInterface::Helper::getCoastingDecel), with the default passenger car's 1500 kg and its
1.8 m x 1.5 m front seen as an ellipse, and scales it down linearly below 10 km/h. ``tests/test_fuel.py`` checks it
against SUMO 1.28's own fuel output on accelerations within millimetres per second squared of the threshold.
"""

from __future__ import annotations

import math

import numpy as np

PC_G_EU4_FUEL = (3014.0, 299.3, 0.0, -149.0, 9.014, 0.0)
"""c0, c1 (a v), c2 (a^2 v), c3 (v), c4 (v^2), c5 (v^3) of HBEFA3 PC_G_EU4 fuel, g/h with v in m/s."""

COASTING_MIN_SPEED_MPS = 0.5
"""Below this speed the engine never counts as coasting (SUMO's zero-speed accuracy)."""
COASTING_FULL_SPEED_MPS = 10.0 / 3.6
"""Below this speed the coasting threshold scales linearly down to 0 (as PHEMlight's coasting deceleration)."""
PASSENGER_MASS_KG = 1500.0
"""SUMO's default mass of a passenger car (our vehicle type sets none)."""
PASSENGER_FRONT_M2 = 1.8 * 1.5 * math.pi / 4.0
"""SUMO's default front surface: the passenger car's width x height as an ellipse."""
_SLOPE = PASSENGER_FRONT_M2 / PASSENGER_MASS_KG * -9.05337017 + -0.00017774
_MASS_TERM = 0.00001066 * PASSENGER_MASS_KG
"""The fit's mass term."""
_OFFSET = -0.38347107
"""The fit's constant."""
_SPEED_TERM = 20.0 * _SLOPE
"""The fit's term of its reference speed."""


def _coasting_decel(v: np.ndarray) -> np.ndarray:
    # the fit's terms in SUMO's order, so that a threshold is SUMO's to the last bit
    return np.minimum(0.0, _SLOPE * v + _MASS_TERM + _OFFSET - _SPEED_TERM)


_AT_FULL_SPEED = _coasting_decel(np.float64(COASTING_FULL_SPEED_MPS))
"""The threshold at 10 km/h, which scales it down below (once, not every step)."""


def coasting_threshold(speed: np.ndarray) -> np.ndarray:
    """Acceleration below which a rolling vehicle burns no fuel, m/s^2."""
    v = np.asarray(speed, dtype=float)
    v_full = COASTING_FULL_SPEED_MPS
    return np.where(v < v_full, v / v_full * _AT_FULL_SPEED, _coasting_decel(v))


def hbefa3_fuel_mg_per_s(speed: np.ndarray, accel: np.ndarray) -> np.ndarray:
    """Fuel rate of PC_G_EU4 cars at ``speed`` (after the step) with ``accel`` (of the step), mg/s."""
    v = np.asarray(speed, dtype=float)
    a = np.asarray(accel, dtype=float)
    c0, c1, c2, c3, c4, c5 = PC_G_EU4_FUEL
    rate = np.maximum((c0 + c1 * a * v + c2 * a * a * v + c3 * v + c4 * v * v + c5 * v * v * v) / 3.6, 0.0)
    coasting = (v > COASTING_MIN_SPEED_MPS) & (a < coasting_threshold(v))
    return np.where(coasting, 0.0, rate)
