"""The original set-up's keys that training parity needs, and the parity table."""

import dataclasses

import numpy as np
import pandas as pd
import pytest

from carl_lib.config import load_profile
from carl_lib.perturbation.sampler import for_family
from carl_lib.reporting.tables import merge_ours, with_paper
from carl_lib.rl.parity import parity_table, policy_parity
from carl_lib.rl.ring_task import RingTask
from carl_lib.rl.training import PolicySpec, learning_rate, training_config, training_digest
from carl_lib.sim.ring import RingSetupError, initial_positions, starting_ring

SMOKE = load_profile("smoke")
ORIGINAL = load_profile("original")


def test_bunching_leaves_the_room_ahead_of_the_last_vehicle():
    ring = SMOKE.replace(ring={"bunching_m": 50.0}).ring  # 22 vehicles over 260 - 50 m, as FLOW's bunching=50 asks
    x = initial_positions(ring)
    assert np.allclose(np.diff(x), 210 / 22)
    assert ring.length_m - x[-1] == pytest.approx(50 + 210 / 22)  # the RV's front-to-front room: 59.5 m
    with pytest.raises(RingSetupError, match="too short"):
        initial_positions(SMOKE.replace(ring={"bunching_m": 160.0}).ring)


def test_the_original_starts_every_ring_evenly_as_flow_did():
    # FLOW's runs of the authors' RL environments: x0 = 0, 11.82, ..., 248.18 m (the reset's bunching never applies)
    for family in ("rl", "classic"):
        assert np.allclose(initial_positions(starting_ring(ORIGINAL.ring, family)), np.arange(22) * 260 / 22)
    bunched_rl = ORIGINAL.replace(ring={"bunching_m": 50.0, "bunching_scope": "rl"}).ring
    assert starting_ring(bunched_rl, "rl").bunching_m == 50.0
    assert starting_ring(bunched_rl, "classic").bunching_m == 0.0
    everything = dataclasses.replace(bunched_rl, bunching_scope="all")
    assert starting_ring(everything, "classic").bunching_m == 50.0


def test_the_original_perturbed_rl_runs_by_braking_only():
    assert for_family(ORIGINAL.perturbation, "rl").intensity_range_mps2 == (-3.0, -1.0)
    assert for_family(ORIGINAL.perturbation, "classic").intensity_range_mps2 == (-3.0, 3.0)
    assert for_family(SMOKE.perturbation, "rl") == SMOKE.perturbation  # the paper: one perturbation model


def test_learning_rate_schedule_of_the_original():
    assert learning_rate(ORIGINAL, 0) == pytest.approx(1e-4)
    assert learning_rate(ORIGINAL, 50_000) == pytest.approx(7.5e-5)
    assert learning_rate(ORIGINAL, 3_000_000) == pytest.approx(5e-5)
    assert learning_rate(SMOKE, 123) == SMOKE.rl.learning_rate  # no schedule: the constant rate


def test_wu_trains_with_its_own_ppo_values_in_the_original():
    wu, leader = PolicySpec("wu_p05", "wu", 0.05), PolicySpec("efficiency_leader", "efficiency", 0.05)
    cfg = training_config(ORIGINAL, wu)
    assert (cfg.rl.n_epochs, cfg.rl.clip_range, cfg.rl.clip_range_vf) == (10, 0.3, 10.0)
    assert (cfg.rl.horizon_steps, cfg.rl.n_rings, cfg.rl.ring_length_range_m) == (6000, 20, (220.0, 270.0))
    assert training_config(ORIGINAL, leader) is ORIGINAL and training_config(SMOKE, wu) is SMOKE
    assert training_digest(ORIGINAL, wu) != training_digest(SMOKE, wu)
    assert training_digest(ORIGINAL, wu) == training_digest(ORIGINAL.replace(rl={"workers": 7}), wu)


def test_each_episode_draws_a_whole_ring_length():
    cfg = SMOKE.replace(rl={"ring_length_range_m": [220, 270], "horizon_steps": 5}, ring={"warmup_steps": 5})
    task = RingTask(cfg, "wu", 0.05, n_rings=2, seed=1)
    lengths = []
    for _ in range(12):
        task.reset()
        lengths.append(task.cfg.ring.length_m)
    assert all(220 <= L <= 270 and float(L).is_integer() for L in lengths) and len(set(lengths)) > 3
    again = RingTask(cfg, "wu", 0.05, n_rings=2, seed=1)
    again.reset()
    assert again.cfg.ring.length_m == lengths[0]  # seeded


def _row(method, ttc, drac, fe, flow, pen=0.05):
    return {
        "method": method,
        "penetration": pen,
        "n_rollouts": 1,
        "collisions": 0,
        **{
            f"{m}_{s}": v
            for m, v in zip(("ttc_s", "drac_mps2", "fuel_economy_mpg", "throughput_vph"), (ttc, drac, fe, flow))
            for s in ("mean",)
        },
        **{
            f"{m}_{s}": 0.0
            for m in ("ttc_s", "drac_mps2", "fuel_economy_mpg", "throughput_vph")
            for s in ("std", "n_finite")
        },
    }


def test_parity_table_ratios_and_goal():
    table = pd.DataFrame(
        [
            _row("wu", 9.0, 1.05, 10.0, 950),
            _row("wu_authors", 10.0, 1.0, 10.0, 1000),
            _row("ours_efficiency", 1.0, 3.0, 12.0, 1300),
            _row("ours_authors_efficiency", 2.0, 1.0, 12.0, 1300),
        ]
    )
    parity = parity_table(table).set_index(["method", "metric"])
    assert parity.loc[("wu", "ttc_s"), "ratio"] == pytest.approx(0.9) and parity.loc[("wu", "ttc_s"), "meets_goal"]
    assert parity.loc[("wu", "drac_mps2"), "meets_goal"]  # 1.05 <= 1.1 x theirs
    assert not parity.loc[("ours_efficiency", "drac_mps2"), "meets_goal"]  # 3 x theirs
    assert not parity.loc[("ours_efficiency", "ttc_s"), "meets_goal"]  # half of theirs


def test_policy_parity_covers_every_policy_at_every_penetration():
    table = pd.DataFrame(
        [
            _row("wu", 9.0, 1.05, 10.0, 950, pen=0.2),
            _row("wu_authors", 10.0, 1.0, 10.0, 1000, pen=0.2),
            _row("ours_safety", 4.0, 0.5, 8.0, 800),
            _row("ours_authors_safety", 5.0, 0.5, 8.0, 800),
            _row("ours_safety", 3.0, 0.2, 9.0, 900, pen=0.6),
            _row("ours_authors_safety", 2.0, 0.4, 9.0, 900, pen=0.6),
            _row("ours_efficiency", 1.0, 1.0, 1.0, 1, pen=0.6),  # the authors' beside it is missing: no row
        ]
    )
    flags = {("ours_authors_safety", 0.6): ["the ring stands still"], ("wu", 0.2): ["tailgates"]}
    parity = policy_parity(table, flags).set_index(["method", "penetration", "metric"])
    assert len(parity) == 3 * 4
    assert parity.loc[("ours_safety", 0.05, "ttc_s"), "ratio"] == pytest.approx(0.8)
    assert not parity.loc[("ours_safety", 0.05, "ttc_s"), "meets_goal"]
    assert parity.loc[("ours_safety", 0.6, "drac_mps2"), "ratio"] == pytest.approx(0.5)
    assert parity.loc[("ours_safety", 0.6, "ttc_s"), "policies"] == "safety_leader + safety_follower_p60"
    assert parity.loc[("ours_safety", 0.05, "ttc_s"), "policies"] == "safety_leader"
    assert parity.loc[("wu", 0.2, "ttc_s"), "policies"] == "wu_p20"
    assert parity.loc[("ours_safety", 0.6, "ttc_s"), "implausible"] == "authors"
    assert parity.loc[("wu", 0.2, "ttc_s"), "implausible"] == "ours"
    assert parity.loc[("ours_safety", 0.05, "ttc_s"), "implausible"] == ""
    # the 5 % table keeps to the two notebook 06 trains for parity: the safety rows are not among them
    assert parity_table(table).empty


def test_the_authors_rows_merge_and_compare_with_the_papers():
    table = pd.DataFrame(
        [_row("ours_authors_safety", 8.0, 0.4, 5.0, 500), _row("ours_authors_efficiency", 1.0, 2.0, 12.0, 1200)]
    )
    merged = with_paper(merge_ours(table)).set_index("method")
    row = merged.loc["ours_authors"]
    assert (row.ttc_s_mean, row.drac_mps2_mean, row.fuel_economy_mpg_mean) == (8.0, 0.4, 12.0)
    assert row.ttc_s_paper == pytest.approx(7.95)  # the paper's "Ours" at 5 %


def test_what_a_training_digest_depends_on(some_classifier):
    leader = PolicySpec("safety_leader", "safety", 0.05)
    base = training_digest(ORIGINAL, leader, some_classifier)
    assert training_digest(ORIGINAL.replace(rl={"timesteps_leader": 1}), leader, some_classifier) == base  # budget
    assert training_digest(ORIGINAL.replace(wu_ppo={"n_rings": 3}), leader, some_classifier) == base  # Wu's values
    assert training_digest(ORIGINAL.replace(congestion={"zone_m": 50.0}), leader, some_classifier) != base
    other = type(some_classifier)(
        [w * 2 for w in some_classifier.weights], some_classifier.biases, some_classifier.mean, some_classifier.std, {}
    )
    assert training_digest(ORIGINAL, leader, other) != base  # a retrained classifier retrains the leader


def test_the_free_flow_hold_redoes_rollouts_and_never_retrains():
    """The hold acts at test only: every one of its keys is in a rollout's identity, none in a training digest;
    so ``original_head`` (the last commit's hold) trains exactly what ``original`` trains."""
    from carl_lib.evaluation.rollout import rollout_identity
    from carl_lib.rl.training import paper_policies

    held = ORIGINAL.replace(rl={"hold_safety_leaders": True})
    assert rollout_identity(held, "ours_safety", 0.05, 0) != rollout_identity(ORIGINAL, "ours_safety", 0.05, 0)
    head = load_profile("original_head")
    for spec in paper_policies():
        assert training_digest(held, spec) == training_digest(ORIGINAL, spec)
        assert training_digest(head, spec) == training_digest(ORIGINAL, spec)


def test_followers_need_the_classifier_their_leader_sees():
    with pytest.raises(ValueError, match="needs the congestion classifier"):
        RingTask(SMOKE, "follower", 0.2, leader_policy=lambda obs: obs[:, 0] * 0)
