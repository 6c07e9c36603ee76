"""Notebook 08's sweep: densities as ring lengths, the wave amplitude, where a method starts to stabilise."""

import pandas as pd
import pytest

from carl_lib.config import load_profile
from carl_lib.evaluation.sweep import (
    density_config,
    ring_length_m,
    stabilising_penetration,
    sweep_tasks,
    wave_amplitude,
)


def test_density_sets_the_ring_length():
    assert ring_length_m(22, 85.0) == pytest.approx(258.8235294)
    assert ring_length_m(22, 100.0) == pytest.approx(220.0)
    cfg = density_config(load_profile("smoke"), 70.0)
    assert cfg.ring.length_m == pytest.approx(22 / 0.07)
    assert cfg.rollout.backend == "twin" and cfg.rollout.trajectory == "rv_window"  # the driving checks' gaps
    with pytest.raises(ValueError, match="positive"):
        ring_length_m(22, 0.0)


def test_tasks_put_policies_only_where_they_were_trained():
    import carl_lib.rl  # noqa: F401  (registers the RL methods)

    cfg = load_profile("paper")
    tasks = sweep_tasks(cfg)
    idm = [t for t in tasks if t.method == "idm"]
    assert {t.penetration for t in idm} == {0.0} and len(idm) == cfg.sweep.n_seeds
    assert {t.penetration for t in tasks if t.method == "lacc"} == set(cfg.sweep.penetrations) - {0.0}
    assert {t.penetration for t in tasks if t.method == "wu"} == {0.05, 0.2, 0.4, 0.6}
    assert len(cfg.sweep.penetrations) >= 10 and len(cfg.sweep.densities_veh_per_km) >= 3


def test_wave_amplitude_averages_the_window_only():
    metrics = {
        "speed_series": {"step": [0, 10, 20, 30, 40], "std_mps": [9.0, 1.0, 2.0, 3.0, 9.0]},
        "window": {"start_step": 10, "end_step": 40},
    }
    assert wave_amplitude(metrics) == pytest.approx(2.0)


def test_stabilising_penetration_is_where_it_stays_stable():
    table = pd.DataFrame(
        {
            "method": ["bcm"] * 5,
            "density_veh_per_km": [85.0] * 5,
            "penetration": [0.05, 0.2, 0.4, 0.6, 0.8],
            "stabilised": [True, False, True, True, True],  # a lucky 5 % does not count: 20 % is not stable
        }
    )
    assert stabilising_penetration(table, "bcm", 85.0) == 0.4
    table.loc[4, "stabilised"] = False
    assert stabilising_penetration(table, "bcm", 85.0) is None


def test_a_ring_slower_than_half_the_idm_rings_speed_at_its_density_is_stalled():
    from carl_lib.evaluation.sweep import stalled

    table = pd.DataFrame(
        {
            "method": ["idm", "idm", "fs", "fs", "fs"],
            "density_veh_per_km": [70.0, 100.0, 70.0, 100.0, 100.0],
            "mean_speed_mps": [4.0, 2.0, 1.9, 0.99, 1.0],  # 1.9 is under half of 70's 4.0; 1.0 is half of 2.0
        }
    )
    assert stalled(table, 0.5).tolist() == [False, False, True, True, False]
