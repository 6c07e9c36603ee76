"""Each controller against values computed by hand from its formula."""

import math

import numpy as np
import pytest

from carl_lib.config import BCMParams, FollowerStopperParams, IDMParams, LACCParams, PIWSParams
from carl_lib.controllers import (
    CONTROLLERS,
    ControllerSpec,
    UnknownControllerError,
    bcm,
    follower_stopper,
    get_controller,
    idm,
    idm_equilibrium_speed,
    idm_noise,
    lacc,
    piws,
    register,
)
from carl_lib.controllers.lacc import lacc_memory
from carl_lib.controllers.neighbourhood import Neighbourhood
from carl_lib.controllers.piws import piws_memory


def nb(speed, gap, leader_speed, follower_gap=None, follower_speed=None):
    arr = lambda x: np.atleast_1d(np.asarray(x, dtype=float))  # noqa: E731
    fg = gap if follower_gap is None else follower_gap
    fs = speed if follower_speed is None else follower_speed
    return Neighbourhood(arr(speed), arr(gap), arr(leader_speed), arr(fg), arr(fs))


def test_idm_hand_computed():
    p = IDMParams()
    # v = 10, v_l = 8, s = 20: s* = 2 + 10 + 10*2/(2*sqrt(1.5)) = 12 + 8.164966; a = 1 - (1/3)^4 - (s*/20)^2
    s_star = 12 + 20 / (2 * math.sqrt(1.5))
    expected = 1 - (10 / 30) ** 4 - (s_star / 20) ** 2
    assert idm(nb(10, 20, 8), p)[0][0] == pytest.approx(expected, rel=1e-12)
    # standing, far behind: full acceleration a
    assert idm(nb(0, 1e6, 0), p)[0][0] == pytest.approx(1.0, abs=1e-9)
    # fast opening: v T + v dv / (2 sqrt(ab)) = 5 - 8.16 < 0, so max(0, .) leaves s* = s0
    assert idm(nb(5, 10, 9), p)[0][0] == pytest.approx(1 - (5 / 30) ** 4 - (2 / 10) ** 2)


def test_idm_equilibrium_of_the_papers_ring():
    v = idm_equilibrium_speed(260 / 22 - 5, IDMParams())
    assert v == pytest.approx(4.82, abs=0.01)
    assert idm(nb(v, 260 / 22 - 5, v), IDMParams())[0][0] == pytest.approx(0.0, abs=1e-9)


def test_idm_noise_has_flows_scale():
    noise = idm_noise(np.random.default_rng(0), 200_000, IDMParams(noise_sigma=0.2), 0.1)
    assert noise.std() == pytest.approx(math.sqrt(0.1) * 0.2, rel=0.01)


@pytest.mark.parametrize("n_rings", [1, 3])
def test_noise_drawn_in_blocks_is_the_step_by_step_stream(n_rings):
    """A block of steps drawn at once gives every step the numbers it would draw alone, bit for bit, across a
    block's edge too (a rollout's noise generators draw nothing else)."""
    from carl_lib.config import load_profile
    from carl_lib.sim.control import FleetController
    from carl_lib.sim.ring import make_fleet
    from carl_lib.sim.twin_ring import stack_fleets

    cfg = load_profile("smoke")
    fleet = make_fleet(cfg.ring.n_vehicles, 0.0, "idm")
    fleet = stack_fleets([fleet] * n_rings) if n_rings > 1 else fleet
    n = len(fleet.ids)
    noise = {}
    for block in (1, 4):
        ctrl = FleetController(cfg, fleet, [np.random.default_rng(s) for s in range(n_rings)], noise_block=block)
        noise[block] = np.array([ctrl._noise(n).copy() for _ in range(10)])
    assert noise[1].shape == (10, n) and np.array_equal(noise[4], noise[1])
    with pytest.raises(ValueError, match="at least 1"):
        FleetController(cfg, fleet, np.random.default_rng(0), noise_block=0)
    ctrl = FleetController(cfg, fleet, [np.random.default_rng(s) for s in range(n_rings)], noise_block=4)
    with pytest.raises(ValueError, match="read-only"):
        ctrl._noise(n)[0] = 1.0  # a row is a view into the block: later steps' noise must not change
    with pytest.raises(ValueError, match="block drawn for"):
        ctrl._noise(n + 1)


def test_next_speed_is_clip_to_the_bit():
    """v + a dt capped to [0, limit] with np.clip's values, a -0.0 and NaN included."""
    from carl_lib.config import RingConfig
    from carl_lib.sim.ring import next_speed

    ring = RingConfig()
    speed = np.array([-0.0, 0.0, 1.0, 29.0, 5.0, np.nan, 3.0])
    accel = np.array([-0.0, -5.0, 2.0, 50.0, np.inf, 0.0, -np.inf])
    ours = next_speed(speed, accel, ring)
    clipped = np.clip(speed + accel * ring.step_s, 0.0, ring.speed_limit_mps)
    assert np.array_equal(ours, clipped, equal_nan=True) and np.array_equal(np.signbit(ours), np.signbit(clipped))


def test_follower_stopper_regions():
    p = FollowerStopperParams(desired_speed_mps=4.55)
    # equal speeds 4: dv_- = 0, thresholds 4.5, 5.25, 6.0; v = min(4, U) = 4
    a, _ = follower_stopper(nb([4, 4, 4, 4], [4.0, 5.0, 5.5, 7.0], [4, 4, 4, 4]), p, dt=0.1)
    v_cmd = np.array([0.0, 4 * (5.0 - 4.5) / 0.75, 4 + (4.55 - 4) * (5.5 - 5.25) / 0.75, 4.55])
    np.testing.assert_allclose(a, (v_cmd - 4) / 0.1)
    # closing at 2 m/s widens the thresholds by 4 / (2 d_k): 5.833, 7.25, 10
    a, _ = follower_stopper(nb(5, 7.0, 3), p, dt=0.1)
    x1, x2 = 4.5 + 4 / 3, 5.25 + 2
    assert a[0] == pytest.approx((3 * (7.0 - x1) / (x2 - x1) - 5) / 0.1)


def test_follower_stopper_original_third_branch_uses_ego_speed():
    p = FollowerStopperParams(third_branch_uses_ego_speed=True)
    a, _ = follower_stopper(nb(2, 5.5, 4), p, dt=0.1)
    assert a[0] == pytest.approx((4 + (4.55 - 2) * (0.25 / 0.75) - 2) / 0.1)


def test_bcm_hand_computed():
    a, _ = bcm(nb(4, 8, 5, follower_gap=6, follower_speed=3), BCMParams(desired_speed_mps=4.55))
    assert a[0] == pytest.approx((8 - 6) + ((5 - 4) - (4 - 3)) + (4.55 - 4))


def test_lacc_paper_form_lags_one_step():
    p = LACCParams(k1=0.3, k2=0.4, h_s=1.0, tau_s=0.1, command_delay_steps=1)
    mem = lacc_memory(1)
    a1, mem = lacc(nb(4, 6, 5), p, mem, dt=0.1)
    assert a1[0] == 0.0  # driven by the command of the previous step, which was 0
    a2, mem = lacc(nb(4, 6, 5), p, mem, dt=0.1)
    assert a2[0] == pytest.approx(0.3 * (6 - 4) + 0.4 * 1)
    original = LACCParams(k1=0.4, k2=0.7, h_s=1.4, tau_s=0.1, command_delay_steps=0)
    a, _ = lacc(nb(4, 6, 5), original, lacc_memory(1), dt=0.1)
    assert a[0] == pytest.approx(0.4 * (6 - 1.4 * 4) + 0.7 * 1)


def test_piws_first_step_and_history_window():
    p = PIWSParams(history_steps=3)
    mem = piws_memory(1, p)
    # v = 4, v_l = 5, gap 10: U = 4, v_target = 4 + 3/23; dx_s = max(2, 4) = 4; alpha = 1, beta = 0.5
    a, mem = piws(nb(4, 10, 5), p, mem, dt=0.1)
    v_target = 4 + (10 - 7) / 23
    v_cmd = 0.5 * v_target
    assert a[0] == pytest.approx((v_cmd - 4) / 0.1)
    assert mem.command[0] == pytest.approx(v_cmd)
    for v in (5, 6, 7):
        _, mem = piws(nb(v, 10, 5), p, mem, dt=0.1)
    assert mem.history[0].mean() == pytest.approx(6.0)  # only the last three speeds remain
    a, _ = piws(nb(0, 100, 30), PIWSParams(), piws_memory(1, PIWSParams()), dt=0.1)
    assert a[0] == pytest.approx(2.6)  # capped at max_accel


def test_registry_names_and_extension():
    assert {"idm", "fs", "piws", "bcm", "lacc"} <= set(CONTROLLERS)
    with pytest.raises(UnknownControllerError, match="unknown method 'xyz'; registered: .*'fs'"):
        get_controller("xyz")

    def constant(nbh, params, memory, dt):
        return np.full(len(nbh.speed), 0.5), memory

    register("constant_test", ControllerSpec(constant))
    try:
        assert get_controller("constant_test").accel(nb(1, 1, 1), None, None, 0.1)[0][0] == 0.5
        assert get_controller("constant_test").module == __name__  # the grid's workers import this module
        register("constant_test", ControllerSpec(constant, label="again"))  # this module again: a re-import
        assert get_controller("constant_test").label == "again"
        with pytest.raises(ValueError, match="'fs' is registered already"):
            register("fs", ControllerSpec(constant))  # another module's name
    finally:
        CONTROLLERS.pop("constant_test")
