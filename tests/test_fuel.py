"""SUMO's HBEFA3 PC_G_EU4 fuel model in NumPy: hand-computed cases, and equal to SUMO's own output."""

import numpy as np
import pytest

from carl_lib.config import load_profile
from carl_lib.sim.fuel import coasting_threshold, hbefa3_fuel_mg_per_s
from carl_lib.sim.ring import make_fleet
from carl_lib.sim.sumo_ring import SumoRing


def test_hand_computed_rates():
    # idle: c0 / 3.6; 10 m/s at 0.5 m/s^2: (3014 + 299.3 * 5 - 149 * 10 + 9.014 * 100) / 3.6
    assert hbefa3_fuel_mg_per_s(0.0, 0.0) == pytest.approx(3014 / 3.6)
    assert hbefa3_fuel_mg_per_s(10.0, 0.5) == pytest.approx(3921.9 / 3.6)
    # cruising at 20 m/s: (3014 - 2980 + 3605.6) / 3.6
    assert hbefa3_fuel_mg_per_s(20.0, 0.0) == pytest.approx(3639.6 / 3.6)


def test_coasting_turns_the_engine_off_only_when_rolling():
    # SUMO's fit for 1500 kg and a front of 1.8 x 1.5 m * pi / 4 = 2.1206 m^2: slope 2.1206 / 1500 * -9.05337 -
    # 0.00017774 = -0.012977, offset 1500 * 1.066e-5 - 0.383471 + 20 * 0.012977 = -0.107948
    assert coasting_threshold(np.array(10.0)) == pytest.approx(-0.107948 - 0.12977, abs=1e-5)
    assert hbefa3_fuel_mg_per_s(10.0, -0.3) == 0.0  # below the threshold of about -0.238
    assert hbefa3_fuel_mg_per_s(10.0, -0.2) > 0.0
    assert hbefa3_fuel_mg_per_s(0.4, -3.0) > 0.0  # below 0.5 m/s the engine idles whatever the deceleration
    # below 10 km/h the threshold shrinks linearly to zero
    assert coasting_threshold(np.array(10 / 7.2)) == pytest.approx(coasting_threshold(np.array(10 / 3.6)) / 2)


def driven_ring(steps: int, seed: int, at_the_edge: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Fuel rates by the model and by SUMO of a ring steered through 0-30 m/s: random accelerations, or for a share
    ``at_the_edge`` of the vehicle-steps one within a few mm/s^2 of the coasting threshold."""
    ring = load_profile("smoke").ring
    fleet = make_fleet(ring.n_vehicles, 0.0, "idm")
    rng = np.random.default_rng(seed)
    ours, sumo = [], []
    with SumoRing(ring, fleet) as sim:
        state = sim.reset()
        for k in range(steps):
            target = 15 + 14 * np.sin(k / 150 + np.arange(ring.n_vehicles))
            steer = np.clip(0.5 * (target - state.speed), -4.5, 3)
            if at_the_edge:
                edge = coasting_threshold(state.speed) + rng.normal(0, 0.003, ring.n_vehicles)
                accel = np.where(rng.random(ring.n_vehicles) < at_the_edge, edge, steer)
            else:
                accel = steer + rng.normal(0, 0.7, ring.n_vehicles)
            after = sim.step(accel)
            ours.append(hbefa3_fuel_mg_per_s(after.speed, (after.speed - state.speed) / ring.step_s))
            sumo.append(after.fuel_mg_per_s)
            state = after
    return np.array(ours), np.array(sumo)


@pytest.mark.sumo
def test_equal_to_sumo_on_the_same_trajectory():
    """A ring driven through 0-30 m/s with random accelerations: every step's rate as SUMO reports it."""
    ours, sumo = driven_ring(1500, 3)
    assert (sumo == 0).mean() > 0.1 and (sumo > 0).mean() > 0.5  # coasting and burning both covered
    assert np.array_equal(ours, sumo)


@pytest.mark.sumo
def test_coasting_cut_off_equal_to_sumo_at_its_edge():
    """Accelerations within a few mm/s^2 of the threshold, most steps: SUMO and the model switch the engine off
    on exactly the same vehicle-steps (a fitted threshold missed 246 of 88,000 such steps)."""
    ours, sumo = driven_ring(2000, 5, at_the_edge=0.6)
    assert (sumo == 0).sum() > 10_000 and (sumo > 0).sum() > 10_000
    assert np.array_equal(ours == 0, sumo == 0) and np.array_equal(ours, sumo)
