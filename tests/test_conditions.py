"""The safety-leader conditions of notebook 07: each one a real change of the profile they were made for."""

from carl_lib.config import load_profile
from carl_lib.rl.safety_leader_conditions import CONDITIONS


def test_every_condition_changes_the_original_profiles_evaluation():
    """A condition that leaves the profile as it is (a key it already holds at that value) would print a row
    identical to the evaluation's and read as evidence."""
    cfg = load_profile("original")
    for name, change in CONDITIONS.items():
        change = dict(change)
        perturb = change.pop("perturb", True)
        if name == "the profile's evaluation":
            assert not change and perturb
            continue
        assert not perturb or cfg.replace(**change) != cfg, name
    # the hold of their last commit reaches the safety leader, which the original profile does not hold
    hold = cfg.replace(**CONDITIONS["free-flow hold of their last commit (0.60, safety leaders too)"])
    assert not cfg.rl.hold_safety_leaders and hold.rl.hold_safety_leaders and hold.rl.free_flow_hold_factor == 0.6


def test_conditions_in_worker_processes_give_the_numbers_made_here():
    from carl_lib.config import load_profile
    from carl_lib.rl.safety_leader_conditions import condition_rows

    cfg = load_profile("smoke").replace(rollout={"backend": "twin"})
    chosen = {k: CONDITIONS[k] for k in ("the profile's evaluation", "no perturbations")}
    here = condition_rows(cfg, seeds=range(2), conditions=chosen)
    apart = condition_rows(cfg, seeds=range(2), conditions=chosen, workers=2)
    assert list(here.index) == list(chosen)
    assert here.equals(apart)
    assert here.loc["no perturbations"].ring_speed_mps != here.loc["the profile's evaluation"].ring_speed_mps
