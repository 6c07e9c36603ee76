"""SUMO's IDM next speed (the speed-mode-25 cap of the original runs): hand-computed, and against SUMO itself."""

import subprocess

import numpy as np
import pytest

from carl_lib.sim.sumo_idm import SumoIDMType, sumo_idm_speed
from carl_lib.sim.sumo_ring import sumo_binary

FLOW_RV = SumoIDMType(accel_mps2=2.6, decel_mps2=4.5, tau_s=1.0, min_gap_m=0.1)


def test_one_substep_by_hand():
    # v 5, leader 4, gap 10: s* = 0.1 + 5 + 5 * 1 / (2 sqrt(11.7)) = 5.830932..., a = 2.6 (1 - (5/30)^4 - (s*/10)^2)
    s_star = 0.1 + 5.0 + 5.0 / (2.0 * np.sqrt(2.6 * 4.5))
    a = 2.6 * (1.0 - (5.0 / 30.0) ** 4 - (s_star / 10.0) ** 2)
    got = sumo_idm_speed(np.array([10.0]), np.array([5.0]), np.array([4.0]), FLOW_RV, 30.0, 0.1)
    assert got[0] == pytest.approx(5.0 + 0.1 * a, abs=1e-15)


def test_the_cap_forbids_the_tailgating_the_authors_wu_drove_in_our_ring():
    # 5.09 m/s at a 1.0 m gap behind an equally fast leader: SUMO's IDM stops the vehicle within the step
    assert sumo_idm_speed(np.array([1.0]), np.array([5.09]), np.array([5.09]), FLOW_RV, 30.0, 0.1)[0] == 0.0
    # at 6 m and 5 m/s the CARL RV's type (minGap 0.1) may still speed up, Wu's (minGap 2.5) must brake
    ahead = (np.array([6.0]), np.array([5.0]), np.array([5.0]))
    assert sumo_idm_speed(*ahead, FLOW_RV, 30.0, 0.1)[0] > 5.0
    assert sumo_idm_speed(*ahead, SumoIDMType(min_gap_m=2.5), 30.0, 0.1)[0] < 5.0


def test_two_substeps_when_the_step_is_half_a_second():
    v, vl, g = 3.0, 2.0, 8.0
    got = sumo_idm_speed(np.array([g]), np.array([v]), np.array([vl]), FLOW_RV, 30.0, 0.5)[0]
    for _ in range(2):  # int(0.5 / 0.25 + 0.5) = 2 sub-steps of 0.25 s, the gap moved by the closing distance
        s = max(0.0, v + v * (v - vl) / (2 * np.sqrt(2.6 * 4.5))) + 0.1
        v = max(0.0, v + 2.6 * (1 - (v / 30) ** 4 - s * s / (g * g)) * 0.25)
        g -= max(0.0, (v - vl) * 0.25)
    assert got == pytest.approx(v, abs=1e-15)


@pytest.mark.sumo
def test_sumo_speed_mode_25_caps_a_commanded_speed_at_this_speed(tmp_path):
    """A follower commanded 30 m/s behind a leader that brakes and speeds up: SUMO's speed is our number, exactly."""
    traci = pytest.importorskip("traci")
    (tmp_path / "road.nod.xml").write_text('<nodes><node id="a" x="0" y="0"/><node id="b" x="3000" y="0"/></nodes>')
    (tmp_path / "road.edg.xml").write_text(
        '<edges><edge id="e" from="a" to="b" numLanes="1" speed="30" length="3000"/></edges>'
    )
    net = tmp_path / "road.net.xml"
    subprocess.run(
        [
            sumo_binary("netconvert"),
            "-n",
            str(tmp_path / "road.nod.xml"),
            "-e",
            str(tmp_path / "road.edg.xml"),
            "-o",
            str(net),
            "--no-warnings",
            "true",
        ],
        check=True,
        capture_output=True,
    )
    (tmp_path / "types.add.xml").write_text(
        '<additional><vType id="flow" carFollowModel="IDM" accel="2.6" decel="4.5" tau="1" minGap="0.1" length="5"'
        ' maxSpeed="30" speedDev="0" sigma="0"/><route id="r" edges="e"/></additional>'
    )
    traci.start(
        [
            sumo_binary(),
            "-n",
            str(net),
            "-a",
            str(tmp_path / "types.add.xml"),
            "--step-length",
            "0.1",
            "--no-step-log",
            "true",
            "--collision.action",
            "warn",
            "--no-warnings",
            "true",
        ]
    )
    try:
        traci.vehicle.add("lead", "r", "flow", depart="now", departPos="100", departSpeed="6")
        traci.vehicle.add("ego", "r", "flow", depart="now", departPos="85", departSpeed="6")
        traci.simulationStep()
        traci.vehicle.setSpeedMode("lead", 0)
        traci.vehicle.setSpeedMode("ego", 25)
        lead_speeds = np.concatenate([np.linspace(6, 1, 60), np.full(40, 1.0), np.linspace(1, 7, 100)])
        errors, binding = [], 0
        for lead_next in lead_speeds:
            gap = traci.vehicle.getLanePosition("lead") - 5.0 - traci.vehicle.getLanePosition("ego")
            v, v_lead = traci.vehicle.getSpeed("ego"), traci.vehicle.getSpeed("lead")
            expected = sumo_idm_speed(np.array([gap]), np.array([v]), np.array([v_lead]), FLOW_RV, 30.0, 0.1)[0]
            traci.vehicle.setSpeed("lead", float(lead_next))
            traci.vehicle.setSpeed("ego", 30.0)
            traci.simulationStep()
            errors.append(traci.vehicle.getSpeed("ego") - expected)
            binding += expected < 29.0
    finally:
        traci.close()
    assert binding == len(lead_speeds)  # the cap decided every step
    assert not np.any(errors)  # bit for bit: the same operations in the same order as SUMO's C++


def _controller(cfg, fleet):
    from carl_lib.sim.control import FleetController

    return FleetController(cfg, fleet, np.random.default_rng(0))


def _spread_ring(cfg):
    """An uneven 22-vehicle ring state: every vehicle with its own gap and speed."""
    from carl_lib.sim.ring import RingState, neighbourhood

    n = cfg.ring.n_vehicles
    gaps = np.linspace(3.0, 12.0, n)
    x = np.cumsum(gaps + cfg.ring.vehicle_length_m)
    x *= cfg.ring.length_m / x[-1]  # closes the ring
    state = RingState(step=0, travelled=x, speed=np.linspace(2.0, 6.0, n), fuel_mg_per_s=np.zeros(n))
    return neighbourhood(state, cfg.ring)


def test_sumo_drives_the_rl_rvs_in_warm_up_and_the_frozen_leader_drives_idm():
    from carl_lib.config import load_profile
    from carl_lib.sim.ring import make_fleet

    cfg = load_profile("smoke").replace(rv={"warmup_driver": "sumo_idm"}, failsafe={"scope": "none"})
    nb = _spread_ring(cfg)
    n = cfg.ring.n_vehicles
    human_like = _controller(cfg.replace(rv={"warmup_driver": "idm"}), make_fleet(n, 0.2, "wu", rl=True))
    reference, _ = human_like.accelerations(0, nb)
    for leads_followers in (False, True):
        fleet = make_fleet(n, 0.2, "ours_safety", rl=True, leads_followers=leads_followers)
        accel, _ = _controller(cfg, fleet).accelerations(0, nb)
        by_sumo = np.flatnonzero(fleet.is_rv & ~fleet.frozen_leader)
        v_next = sumo_idm_speed(nb.gap, nb.speed, nb.leader_speed, FLOW_RV, 30.0, 0.1)
        np.testing.assert_allclose(accel[by_sumo], (v_next[by_sumo] - nb.speed[by_sumo]) / 0.1, rtol=0, atol=1e-12)
        others = np.setdiff1d(np.arange(n), by_sumo)  # humans, and the frozen leader: the humans' IDM with noise
        assert np.array_equal(accel[others], reference[others])
        assert len(by_sumo) == (3 if leads_followers else 4)
    # classic RVs drive the humans' IDM in warm-up whatever the key says, as the original's did
    classic, _ = _controller(cfg, make_fleet(n, 0.2, "fs", "fs")).accelerations(0, nb)
    assert np.array_equal(classic, reference)


def test_the_sumo_idm_cap_and_wu_rvs_min_gap():
    from carl_lib.config import load_profile
    from carl_lib.sim.ring import make_fleet

    cfg = load_profile("smoke").replace(failsafe={"model": "sumo_idm", "wu_rv_min_gap_m": 2.5})
    nb = _spread_ring(cfg)
    n = cfg.ring.n_vehicles
    fleet = make_fleet(n, 0.2, "wu", rl=True, wu_type=True)
    ctrl = _controller(cfg, fleet)
    flat_out = np.full(n, 3.0)  # every vehicle asks for 3 m/s^2
    capped = ctrl._failsafe(flat_out, nb)
    min_gap = np.where(fleet.is_rv, 2.5, 0.1)
    v_next = sumo_idm_speed(nb.gap, nb.speed, nb.leader_speed, FLOW_RV, 30.0, 0.1, min_gap)
    np.testing.assert_array_equal(capped, np.minimum(flat_out, (v_next - nb.speed) / 0.1))
    assert (capped < flat_out).all()  # 3 m/s^2 is more than SUMO's IDM (a = 2.6) ever allows
    # Wu's larger minGap caps its RVs harder than the same RVs of another type
    other = _controller(cfg, make_fleet(n, 0.2, "wu", rl=True))._failsafe(flat_out, nb)
    assert (capped[fleet.is_rv] < other[fleet.is_rv]).all() and np.array_equal(
        capped[~fleet.is_rv], other[~fleet.is_rv]
    )
    # by default (0) Wu's RVs keep the minGap every RV has, whatever that is
    wide = cfg.replace(failsafe={"wu_rv_min_gap_m": 0.0, "min_gap_m": 2.5})
    np.testing.assert_array_equal(_controller(wide, fleet).min_gap, np.full(n, 2.5))
    np.testing.assert_array_equal(_controller(cfg.replace(failsafe={"wu_rv_min_gap_m": 0.0}), fleet).min_gap, 0.1)
    with pytest.raises(ValueError, match="failsafe.model must be one of"):
        _controller(cfg.replace(failsafe={"model": "gipps"}), fleet)


def test_wus_rvs_dispersed_as_the_original_placed_them():
    from carl_lib.sim.ring import make_fleet, rv_columns

    # blocks of humans between the RVs: 4, 5, 4, 5 at 20 % (facts §1), 1, 2, 1, 2, ... at 40 %
    assert rv_columns(22, 4, dispersed=True).tolist() == [4, 10, 15, 21]
    assert rv_columns(22, 9, dispersed=True).tolist() == [1, 4, 6, 9, 11, 14, 16, 19, 21]
    assert np.diff(rv_columns(22, 13, dispersed=True)).tolist() == [2, 2, 2, 2, 1, 2, 1, 2, 1, 2, 1, 2]
    assert rv_columns(22, 4).tolist() == [18, 19, 20, 21]  # the platoon of every other method
    assert rv_columns(10, 3, dispersed=True).tolist() == [2, 6, 9]  # other rings: humans spread evenly
    fleet = make_fleet(22, 0.4, "wu", rl=True, wu_type=True, dispersed=True)
    assert fleet.n_rv == 9 and not fleet.is_rv[0] and fleet.ids[1] == "rv_1"


def test_a_dispersed_wu_rollout_drives_exactly_its_scattered_rvs():
    import carl_lib.rl  # noqa: F401
    from carl_lib.authors.drivers import AuthorsWuDriver
    from carl_lib.config import load_profile
    from carl_lib.evaluation.rollout import simulate
    from carl_lib.sim.ring import RingState

    cfg = load_profile("smoke").replace(
        rv={"wu_placement": "dispersed"},
        ring={"warmup_steps": 300},
        perturbation={"start_step": 400, "end_step": 600},
        rollout={"total_steps": 700, "window_start_step": 400, "window_end_step": 600},
    )
    rec = simulate(cfg, "wu_authors", 0.4, 0, backend="twin")
    columns = np.flatnonzero(rec.fleet.is_rv)
    assert columns.tolist() == [1, 4, 6, 9, 11, 14, 16, 19, 21]
    assert AuthorsWuDriver(cfg, 0.4, np.random.default_rng(0)).columns.tolist() == columns.tolist()
    # each scattered RV drives its own policy action: the speed change of column c is the action for column c
    cfg = cfg.replace(failsafe={"scope": "none"}, rl={"evaluation_actions": "mean"})
    rec = simulate(cfg, "wu_authors", 0.4, 0, backend="twin")
    driver = AuthorsWuDriver(cfg, 0.4, np.random.default_rng(0))
    for step in (600, 650, 690):  # after the perturbations (on humans only), the ring uneven
        r = int(np.searchsorted(rec.steps, step))
        state = RingState(step, rec.travelled[r], rec.speed[r], rec.fuel_mg_per_s[r])
        action = np.clip(driver(state), -cfg.rv.accel_bound_mps2, cfg.rv.accel_bound_mps2)
        dv = (rec.speed[r + 1] - rec.speed[r]) / cfg.ring.step_s
        moving = rec.speed[r + 1, columns] > 0.0
        np.testing.assert_allclose(dv[columns][moving], action[moving], rtol=0, atol=1e-9)
        assert moving.sum() >= 5 and np.ptp(action) > 1e-3  # actions that differ, so a mix-up of columns shows
