"""The SUMO ring against physical facts: exact laps, exact integration, IDM equilibrium, stop-and-go."""

import numpy as np
import pytest

from carl_lib.config import RingConfig
from carl_lib.controllers import idm_equilibrium_speed
from carl_lib.sim.control import FleetController
from carl_lib.sim.ring import RingSetupError, initial_positions, make_fleet, neighbourhood, rv_count
from carl_lib.sim.sumo_ring import SimulatorBusyError, SumoRing

pytestmark = pytest.mark.sumo


@pytest.mark.parametrize("length", [157.0, 260.0, 313.7])
def test_lap_is_exactly_L(length):
    ring = RingConfig(length_m=length, n_vehicles=4)
    with SumoRing(ring, make_fleet(4, 0.0, "idm")) as sim:
        sim.reset()
        lanes = sum(sim._sim.lane.getLength(f"{e}_0") for e in ("bottom", "right", "top", "left"))
        assert lanes == pytest.approx(length, abs=1e-9)
        speed = 7.3
        sim.step(np.full(4, speed / ring.step_s))  # jump to a constant speed
        for _ in range(int(3 * length / (speed * ring.step_s))):  # about three laps
            state = sim.step(np.zeros(4))
        expected = initial_positions(ring) + speed * ring.step_s * state.step
        np.testing.assert_allclose(state.travelled, expected, atol=1e-6)
        # SUMO's own odometer agrees, and the ring position wraps at exactly L
        assert sim._sim.vehicle.getDistance("hv_0") == pytest.approx(speed * ring.step_s * state.step, abs=1e-6)
        np.testing.assert_allclose(state.ring_pos(length), np.mod(expected, length), atol=1e-6)


def test_sumo_follows_commanded_accelerations_exactly():
    ring = RingConfig(n_vehicles=22)
    rng = np.random.default_rng(3)
    with SumoRing(ring, make_fleet(22, 0.0, "idm")) as sim:
        state = sim.reset()
        for _ in range(400):
            accel = rng.uniform(-0.5, 1.0, size=22) * (state.speed > 1.0) + 0.5 * (state.speed <= 1.0)
            v_expected = np.clip(state.speed + accel * ring.step_s, 0, ring.speed_limit_mps)
            x_expected = state.travelled + v_expected * ring.step_s  # Euler: position moves by the new speed
            state = sim.step(accel)
            np.testing.assert_allclose(state.speed, v_expected, atol=1e-9)
            np.testing.assert_allclose(state.travelled, x_expected, atol=1e-9)


def run_hv_ring(cfg, steps, seed=0):
    fleet = make_fleet(cfg.ring.n_vehicles, 0.0, "idm")
    ctrl = FleetController(cfg, fleet, np.random.default_rng(seed))
    speeds = []
    with SumoRing(cfg.ring, fleet) as sim:
        state = sim.reset()
        for step in range(steps):
            accel, _ = ctrl.accelerations(step, neighbourhood(state, cfg.ring))
            state = sim.step(accel)
            speeds.append(state.speed)
    return np.array(speeds)


def test_noise_free_uniform_idm_flow_settles_at_the_analytic_equilibrium(paper):
    cfg = paper.replace(idm={"noise_sigma": 0.0})
    speeds = run_hv_ring(cfg, 3000)
    v_eq = idm_equilibrium_speed(260 / 22 - 5, cfg.idm)
    assert v_eq == pytest.approx(4.82, abs=0.01)
    np.testing.assert_allclose(speeds[-1], v_eq, atol=1e-3)
    assert speeds[-1].std() < 1e-9  # uniform flow stays uniform without noise


def test_noise_makes_stop_and_go_waves(paper):
    speeds = run_hv_ring(paper, 3000)
    spread_early, spread_late = speeds[300].std(), speeds[-500:].std(axis=1).mean()
    assert spread_late > 10 * spread_early
    assert speeds[-500:].min() < 1.0  # some vehicles come (nearly) to a stop in the waves


def test_same_seed_same_trajectory(paper):
    a, b = run_hv_ring(paper, 600, seed=5), run_hv_ring(paper, 600, seed=5)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, run_hv_ring(paper, 600, seed=6))


def test_second_live_libsumo_is_refused():
    ring = RingConfig(n_vehicles=4)
    with SumoRing(ring, make_fleet(4, 0.0, "idm")) as first:
        first.reset()
        with pytest.raises(SimulatorBusyError, match="already live"):
            SumoRing(ring, make_fleet(4, 0.0, "idm")).reset()
        first.step(np.zeros(4))  # the first one is untouched
    with SumoRing(ring, make_fleet(4, 0.0, "idm")) as again:  # and a new one may start after close
        again.reset()


def test_penetrations_give_the_papers_platoons():
    assert [rv_count(22, p) for p in (0.05, 0.2, 0.4, 0.6)] == [1, 4, 9, 13]
    fleet = make_fleet(22, 0.4, "fs")
    assert fleet.is_rv.sum() == 9 and fleet.is_rv[-9:].all()  # one consecutive platoon behind HV 0


def test_bad_ring_and_penetration_are_refused():
    with pytest.raises(RingSetupError, match="too short for 22 vehicles"):
        initial_positions(RingConfig(length_m=100.0))
    with pytest.raises(RingSetupError, match=r"penetration must lie in \[0, 1\]"):
        make_fleet(22, 1.5, "fs")
    with pytest.raises(RingSetupError, match="100 % HV baseline"):
        make_fleet(22, 0.2, "idm")
