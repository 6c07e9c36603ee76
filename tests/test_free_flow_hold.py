"""The original's test-time free-flow hold of a CARL leader, on hand-made sequences."""

import numpy as np
import pytest

from carl_lib.congestion.free_flow_hold import FreeFlowHold, zone_mean_speed
from carl_lib.congestion.zones import CONGESTED, FORMING, FREE_FLOW


def test_zone_mean_speed_counts_the_rv_and_the_vehicles_within_the_zone_ahead():
    # ring of 100 m; RV (column 3) at 90: vehicles at 95 (5 ahead), 10 (20 ahead) are in a 20 m zone, 50 is not
    x = np.array([[10.0, 50.0, 95.0, 90.0]])
    v = np.array([[2.0, 9.0, 4.0, 3.0]])
    assert zone_mean_speed(x, v, 3, 100.0, 20.0)[0] == pytest.approx((2.0 + 4.0 + 3.0) / 3)
    assert zone_mean_speed(x, v, 3, 100.0, 4.0)[0] == 3.0  # nobody ahead: the RV alone


def test_a_lone_leader_is_held_from_its_first_estimate_on():
    hold = FreeFlowHold(0.8, window_steps=4, platoon=False)
    a = np.array([0.5])
    out = [
        hold(a, [9.0], [FREE_FLOW], [9.0])[0],  # the step warm-up ends on: no estimate, never held
        hold(a, [3.0], [FREE_FLOW], [4.0])[0],  # estimate 0.8 x 4 = 3.2; 3.0 < 3.2 passes
        hold(a, [3.3], [FORMING], [5.0])[0],  # not free flow: estimate stays 3.2; 3.3 >= 3.2: held
        hold(a, [3.4], [FREE_FLOW], [3.5])[0],  # estimate stays 3.2 (max); held
        hold(a, [3.4], [FREE_FLOW], [9.0])[0],  # past the window: no new estimate, still held
        hold(a, [3.1], [CONGESTED], [1.0])[0],  # below the estimate: passes, whatever the stage
    ]
    assert out == [0.5, 0.5, 0.0, 0.0, 0.0, 0.5]
    assert hold.estimate == pytest.approx(3.2) and hold.held == 3


def test_a_lone_leader_without_an_estimate_is_never_held():
    hold = FreeFlowHold(0.8, window_steps=3, platoon=False)
    out = [hold(np.array([0.5]), [v], [FORMING], [5.0])[0] for v in (1.0, 2.0, 3.0, 4.0, 0.0)]
    assert out == [0.5] * 5 and hold.held == 0


def test_a_platoon_leader_is_held_only_after_the_window_and_the_step_after_it():
    hold = FreeFlowHold(0.7, window_steps=2, platoon=True)
    a = np.array([-0.2, 0.4])
    first = hold(a, [5.0, 5.0], [FREE_FLOW, FREE_FLOW], [5.0, 5.0])  # the step warm-up ends on: 3.5 in both rings
    second = hold(a, [5.0, 5.0], [FREE_FLOW, FORMING], [6.0, 6.0])  # ring 0: 4.2
    third = hold(a, [5.0, 5.0], [FREE_FLOW, FREE_FLOW], [9.0, 9.0])  # the step after the window: neither
    fourth = hold(a, [4.0, 4.0], [FREE_FLOW, FREE_FLOW], [9.0, 9.0])  # 4.0 < 4.2 passes / 4.0 >= 3.5 held
    assert first.tolist() == second.tolist() == third.tolist() == [-0.2, 0.4]
    assert fourth.tolist() == [-0.2, 0.0]
    np.testing.assert_allclose(hold.estimate, [4.2, 3.5])


def test_a_platoon_leader_never_estimated_is_held_for_good_as_in_the_original():
    hold = FreeFlowHold(0.7, window_steps=2, platoon=True)
    out = [hold(np.array([0.3]), [v], [CONGESTED], [5.0])[0] for v in (1.0, 1.0, 1.0, 0.0, 2.5)]
    assert out == [0.3, 0.3, 0.3, 0.0, 0.0]  # estimate 0: every speed is "at least" it


def test_the_profile_says_which_hold():
    from carl_lib.config import load_profile

    paper = load_profile("paper")
    assert FreeFlowHold.of(paper, "efficiency", with_followers=False) is None  # the paper describes no hold
    cfg = paper.replace(rl={"free_flow_hold_factor": 0.8, "platoon_hold_factor": 0.7})
    alone, platoon = FreeFlowHold.of(cfg, "efficiency", False), FreeFlowHold.of(cfg, "efficiency", True)
    assert (alone.factor, alone.window_steps, alone.platoon) == (0.8, 300, False)
    assert (platoon.factor, platoon.window_steps, platoon.platoon) == (0.7, 200, True)
    # the original's notebook holds efficiency leaders only; its last commit, as FLOW ran it, both kinds
    assert FreeFlowHold.of(cfg, "safety", False) is None and FreeFlowHold.of(cfg, "safety", True) is None
    both = cfg.replace(rl={"hold_safety_leaders": True})
    assert FreeFlowHold.of(both, "safety", False).factor == 0.8
    assert load_profile("original").rl.hold_safety_leaders is False
    assert load_profile("original_head").rl.hold_safety_leaders is True
    with pytest.raises(ValueError, match=r"lies in \[0, 1\]"):
        FreeFlowHold(1.5, 300, False)
