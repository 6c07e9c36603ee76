"""Metrics on hand-made trajectories."""

import numpy as np
import pytest

from carl_lib.evaluation import metrics as m


def test_ttc_takes_the_worst_closing_step_and_ignores_opening_ones():
    gap = np.array([[10.0, 10.0], [8.0, 12.0], [6.0, 14.0]])
    speed = np.array([[5.0, 3.0], [6.0, 3.0], [5.0, 3.0]])
    leader = np.array([[3.0, 5.0], [3.0, 5.0], [4.0, 5.0]])
    ttc = m.time_to_collision(gap, speed, leader)
    # vehicle 0 closes at 2, 3, 1 m/s: TTC 5, 2.667, 6 -> 2.667; vehicle 1 only opens -> inf
    assert ttc[0] == pytest.approx(8 / 3)
    assert np.isinf(ttc[1])


def test_drac_factor_and_worst_case():
    gap = np.array([[10.0], [4.0]])
    speed = np.array([[6.0], [5.0]])
    leader = np.array([[4.0], [3.0]])
    assert m.drac(gap, speed, leader, 1.0)[0] == pytest.approx(max(4 / 10, 4 / 4))
    assert m.drac(gap, speed, leader, 2.0)[0] == pytest.approx(0.5)
    assert m.drac(gap, leader, speed)[0] == 0.0  # never closing


def test_lap_completions_and_throughput():
    L = 100.0
    travelled = np.array([[90.0, 10.0], [105.0, 60.0], [190.0, 110.0], [210.0, 150.0]])
    assert m.lap_completions(travelled, L) == 2 + 1
    # 3 laps in 3 steps of 0.1 s -> 3 / 0.3 s * 3600
    assert m.throughput_vph(travelled, L, 0.1) == pytest.approx(3 / 0.3 * 3600)


def test_fuel_economy_known_integral():
    # 1609.344 m (one mile) on 1 gallon: 3785.41 ml = 2,789,848 mg at 737 mg/ml, spent over 10 steps of 0.1 s
    mg_per_gallon = 1 / m.ML_TO_GALLONS * 737.0
    travelled = np.linspace(0, 1609.344, 11)[:, None]
    fuel = np.full((11, 1), mg_per_gallon / 1.0)  # mg/s over 1 s in all
    assert m.fuel_economy_mpg(travelled, fuel, 0.1)[0] == pytest.approx(1.0, rel=1e-5)


def test_summary_uses_finite_values_and_population_std():
    mean, std, n = m.summarise([1.0, 3.0, float("inf"), None])
    assert (mean, std, n) == (2.0, 1.0, 2)
