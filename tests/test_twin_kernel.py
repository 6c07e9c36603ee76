"""The compiled twin kernel equals the NumPy reference bit for bit: each formula on hand-picked and random inputs,
each controller over many calls, and whole rollouts of every controller, failsafe and perturbation path."""

import dataclasses
import math

import numpy as np
import pytest

from carl_lib.config import load_profile
from carl_lib.controllers import bcm, follower_stopper, idm, lacc, piws
from carl_lib.controllers.lacc import lacc_memory
from carl_lib.controllers.neighbourhood import Neighbourhood
from carl_lib.controllers.piws import piws_memory
from carl_lib.evaluation import rollout
from carl_lib.evaluation.kernel_rollout import KERNELS_SWITCH, compiled_wanted, controller_parameters
from carl_lib.sim import twin_kernel as k
from carl_lib.sim.control import safe_speed
from carl_lib.sim.fuel import COASTING_FULL_SPEED_MPS, coasting_threshold, hbefa3_fuel_mg_per_s
from carl_lib.sim.sumo_idm import SumoIDMType, sumo_idm_speed

RNG = np.random.default_rng(2024)
C = k.constants()


def same_bits(a, b) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def each(f, *columns):
    return np.array([f(*row) for row in zip(*columns)])


def neighbourhoods(n=4000):
    speed = RNG.uniform(0.0, 12.0, n)
    speed[:50] = 0.0
    return Neighbourhood(
        speed=speed,
        gap=RNG.uniform(-1.0, 40.0, n),
        leader_speed=RNG.uniform(0.0, 12.0, n),
        follower_gap=RNG.uniform(-1.0, 40.0, n),
        follower_speed=RNG.uniform(0.0, 12.0, n),
    )


def test_numpys_rules_for_max_min_mod_and_sums():
    assert k.np_max(0.0, 1.0) == 1.0 and math.isnan(k.np_max(math.nan, 1.0)) and math.isnan(k.np_max(1.0, math.nan))
    assert k.np_min(0.0, 1.0) == 0.0 and math.isnan(k.np_min(math.nan, 1.0)) and math.isnan(k.np_min(1.0, math.nan))
    x = np.concatenate([RNG.normal(0.0, 500.0, 20000), [0.0, -0.0, 260.0, -260.0, 520.0, 1e-300]])
    assert same_bits(each(lambda t: k.np_mod(t, 260.0), x), np.mod(x, 260.0))  # signed zeros too
    assert same_bits(each(lambda t: k.np_mod(t, -3.5), x), np.mod(x, -3.5))
    for n in [*range(1, 300), 379, 1000, 4097, 10001]:
        a = RNG.normal(0.0, 1.0, n) * 10.0 ** RNG.integers(-6, 6, n)
        assert k.pairwise_sum(a, 0, n) == np.add.reduce(a), n
    row = RNG.uniform(0.0, 30.0, 500)
    assert k.pairwise_sum(row, 100, 379) == row[100:479].sum()  # an offset start


def test_fuel_equals_the_numpy_hbefa3_model_around_every_branch():
    v = np.concatenate([RNG.uniform(0.0, 15.0, 20000), [0.0, 0.5, 0.5000001, COASTING_FULL_SPEED_MPS, 30.0]])
    a = RNG.uniform(-3.0, 3.0, len(v))
    edge = coasting_threshold(v[:5000])  # within a hair of the coasting cut-off, both sides
    a[:5000] = edge + RNG.choice([-1e-12, 0.0, 1e-12], 5000)
    ours = each(lambda speed, accel: k.fuel_mg_per_s(speed, accel, C), v, a)
    assert same_bits(ours, hbefa3_fuel_mg_per_s(v, a))
    assert (ours == 0.0).sum() > 1000 and (ours > 0.0).sum() > 1000  # both branches covered


@pytest.mark.parametrize("delta", [4.0, 4, 3.0, 2.0, 0.5, 1.0, -1.0, 0.0, 1.7])
def test_idm_safe_speeds_and_sumos_idm_equal_numpys(delta):
    """Every exponent NumPy computes otherwise than pow (2 as a square, 0.5 as a root, ...) and some it does not."""
    nb = neighbourhoods()
    p = dataclasses.replace(load_profile("paper").idm, delta=delta)
    ours = each(
        lambda v, g, vl: k.idm_accel(v, g, vl, p.a, p.b, p.T, float(p.delta), p.s0, p.v0, C),
        nb.speed,
        nb.gap,
        nb.leader_speed,
    )
    assert same_bits(ours, idm(nb, p)[0])
    assert same_bits(
        each(lambda g, vl: k.krauss_safe_speed(g, vl, 4.5, 0.1), nb.gap - 0.1, nb.leader_speed),
        safe_speed(nb.gap - 0.1, nb.leader_speed, 4.5, 0.1),
    )
    vt = SumoIDMType(delta=delta)
    min_gap = RNG.choice([0.0, 0.1, 2.5], len(nb.speed))
    for dt in (0.1, 0.5, 1.0):  # one, two and four sub-steps
        theirs = sumo_idm_speed(nb.gap, nb.speed, nb.leader_speed, vt, 10.0, dt, min_gap)
        ours = each(
            lambda g, v, vl, mg: k.sumo_idm_speed(
                g, v, vl, vt.accel_mps2, vt.decel_mps2, vt.tau_s, mg, float(vt.delta), 10.0, dt, C
            ),
            nb.gap,
            nb.speed,
            nb.leader_speed,
            min_gap,
        )
        assert same_bits(ours, theirs), dt


def test_the_models_constants_are_read_at_each_call_never_frozen_into_the_compiled_code(monkeypatch):
    """numba caches a compiled function by its own file: a constant of fuel.py frozen into it would outlive an
    edit of fuel.py. The kernel takes them as an argument, read from their modules at every call."""
    from carl_lib.sim import fuel

    assert C[k.C0] == fuel.PC_G_EU4_FUEL[0] and C[k.IDM_MIN_GAP] == 1e-3
    monkeypatch.setattr(fuel, "PC_G_EU4_FUEL", (6028.0, *fuel.PC_G_EU4_FUEL[1:]))
    edited = k.constants()
    assert edited[k.C0] == 6028.0
    assert k.fuel_mg_per_s(5.0, 0.0, edited) > k.fuel_mg_per_s(5.0, 0.0, C)


@pytest.mark.parametrize("third_branch_uses_ego_speed", [False, True])
def test_follower_stopper_equals_numpys(third_branch_uses_ego_speed):
    nb = neighbourhoods()
    p = load_profile("paper").follower_stopper
    p = type(p)(**{**p.__dict__, "third_branch_uses_ego_speed": third_branch_uses_ego_speed})
    vec, _ = controller_parameters(k.FOLLOWER_STOPPER, p)
    ours = each(lambda v, g, vl: k.follower_stopper(v, g, vl, vec, 0.1), nb.speed, nb.gap, nb.leader_speed)
    assert same_bits(ours, follower_stopper(nb, p)[0])


def test_bcm_equals_numpys():
    nb = neighbourhoods()
    p = load_profile("paper").bcm
    vec, _ = controller_parameters(k.BCM, p)
    ours = each(lambda *r: k.bcm(*r, vec), nb.speed, nb.gap, nb.leader_speed, nb.follower_gap, nb.follower_speed)
    assert same_bits(ours, bcm(nb, p)[0])


@pytest.mark.parametrize("delay", [0, 1])
def test_lacc_equals_numpys_over_many_steps(delay):
    p = load_profile("paper").lacc
    p = type(p)(**{**p.__dict__, "command_delay_steps": delay})
    vec, _ = controller_parameters(k.LACC, p)
    n = 50
    memory, last_accel, last_command = lacc_memory(n), np.zeros(n), np.zeros(n)
    for _ in range(30):
        nb = neighbourhoods(n)
        theirs, memory = lacc(nb, p, memory, 0.1)
        pairs = [
            k.lacc(v, g, vl, vec, a, c, 0.1)
            for v, g, vl, a, c in zip(nb.speed, nb.gap, nb.leader_speed, last_accel, last_command)
        ]
        last_accel, last_command = np.array([a for a, _ in pairs]), np.array([c for _, c in pairs])
        assert same_bits(last_accel, theirs) and same_bits(last_command, memory.command)


@pytest.mark.parametrize("history_steps", [5, 379])
def test_piws_equals_numpys_as_its_history_fills_and_wraps(history_steps):
    p = load_profile("paper").piws
    p = type(p)(**{**p.__dict__, "history_steps": history_steps})
    vec, h = controller_parameters(k.PI_WITH_SATURATION, p)
    n = 7
    memory, history, command = piws_memory(n, p), np.zeros((n, h)), np.zeros(n)
    for count in range(1, 2 * history_steps + 3):
        nb = neighbourhoods(n)
        theirs, memory = piws(nb, p, memory, 0.1)
        history[:, (count - 1) % h] = nb.speed
        pairs = [
            k.piws(j, nb.speed[j], nb.gap[j], nb.leader_speed[j], vec, history, count, command[j], 0.1)
            for j in range(n)
        ]
        ours, command = np.array([a for a, _ in pairs]), np.array([c for _, c in pairs])
        assert same_bits(ours, theirs) and same_bits(command, memory.command), count


SHORT = {
    "ring": {"warmup_steps": 600},
    "perturbation": {"start_step": 800, "end_step": 1600, "bc_model_path": "carl_lib/pretrained/authors/bc_model.npz"},
    "rollout": {"total_steps": 1800, "window_start_step": 800, "window_end_step": 1600, "backend": "twin"},
}
FIELDS = ("travelled", "speed", "gap", "leader_speed", "fuel_mg_per_s", "perturbed", "summary_speed", "start_travelled")


def both_ways(monkeypatch, cfg, method, penetration, seeds, detail=None):
    runs = {}
    for mode in ("numpy", "compiled"):
        monkeypatch.setenv(KERNELS_SWITCH, mode)
        model = rollout.profile_bc_model(cfg)  # the profile's: the BC model's pauses covered
        runs[mode] = rollout.simulate_batch(cfg, method, penetration, seeds, model, backend="twin", detail=detail)
    return runs["numpy"], runs["compiled"]


def assert_same_rollouts(reference, compiled):
    for a, b in zip(reference, compiled, strict=True):
        for name in FIELDS:
            assert same_bits(getattr(a, name), getattr(b, name)), name
        assert (a.collisions, a.bc_calls) == (b.collisions, b.bc_calls)


@pytest.mark.parametrize(
    "method, penetration", [("idm", 0.0), ("fs", 0.05), ("fs", 0.4), ("piws", 0.2), ("bcm", 0.6), ("lacc", 0.2)]
)
def test_rollouts_of_every_controller_equal_the_numpy_loop(monkeypatch, method, penetration):
    cfg = load_profile("smoke").replace(**SHORT)
    reference, compiled = both_ways(monkeypatch, cfg, method, penetration, [0, 1, 2])
    assert_same_rollouts(reference, compiled)
    assert sum(r.bc_calls for r in reference) > 0  # the BC model's pauses covered
    assert reference[0].speed.std() > 0.1


@pytest.mark.parametrize(
    "failsafe",
    [
        {"model": "sumo_idm"},
        {"model": "sumo_idm", "scope": "hv", "wu_rv_min_gap_m": 2.5},
        {"scope": "hv"},
        {"scope": "none"},
    ],
)
def test_rollouts_under_every_failsafe_equal_the_numpy_loop(monkeypatch, failsafe):
    cfg = load_profile("smoke").replace(**SHORT, failsafe=failsafe)
    reference, compiled = both_ways(monkeypatch, cfg, "fs", [0.05, 0.4], [3, 4], detail=(799, 1600))
    assert_same_rollouts(reference, compiled)


def test_rollouts_without_a_bc_model_warn_on_both_paths(monkeypatch):
    cfg = load_profile("smoke").replace(**{**SHORT, "perturbation": {**SHORT["perturbation"], "bc_model_path": ""}})
    with pytest.warns(UserWarning, match="no behavioural-cloning model"):
        reference, compiled = both_ways(monkeypatch, cfg, "bcm", 0.2, [0])
    assert_same_rollouts(reference, compiled)


def test_the_kernel_runs_on_the_arc_keeping_twin_with_controllers_it_knows_and_its_switch_is_checked(monkeypatch):
    from carl_lib.evaluation.kernel_rollout import kernel_runs
    from carl_lib.evaluation.methods import get_method
    from carl_lib.sim.control import FleetController
    from carl_lib.sim.ring import make_fleet
    from carl_lib.sim.twin_ring import TwinRing

    cfg = load_profile("smoke")
    fleet = make_fleet(22, 0.2, "fs", "fs")
    controller = FleetController(cfg, fleet, np.random.default_rng(0))
    twin = TwinRing(cfg.ring, sumo_positions=True)
    assert kernel_runs(controller, twin, has_driver=False)
    assert not kernel_runs(controller, TwinRing(cfg.ring), has_driver=False)  # training's unwrapped positions
    assert not kernel_runs(controller, object(), has_driver=False)  # SUMO
    assert kernel_runs(controller, twin, has_driver=True)  # a policy drives the RVs
    controller.spec = dataclasses.replace(controller.spec, accel=lambda nb, p, memory, dt: (nb.speed * 0.0, memory))
    assert not kernel_runs(controller, twin, has_driver=False)  # a controller of its own: the NumPy loop
    assert get_method("fs").driver is None
    monkeypatch.setenv(KERNELS_SWITCH, "fast")
    with pytest.raises(ValueError, match="CARL_KERNELS='fast'"):
        compiled_wanted()
    monkeypatch.setenv(KERNELS_SWITCH, "numpy")
    assert not compiled_wanted()


@pytest.mark.parametrize("method, penetration", [("wu", 0.2), ("ours_efficiency", 0.2), ("ours_authors_safety", 0.05)])
def test_rollouts_driven_by_policies_equal_the_numpy_loop(monkeypatch, method, penetration):
    """The kernel asks for the policies' accelerations at every step after warm-up (and lets SUMO's IDM drive the
    RL RVs in warm-up, as the original profile has it): the same rollouts as the NumPy loop."""
    import carl_lib.rl  # noqa: F401  (registers the RL methods)

    cfg = load_profile("original").replace(**SHORT)
    assert cfg.rv.warmup_driver == "sumo_idm"
    reference, compiled = both_ways(monkeypatch, cfg, method, penetration, [0, 1])
    assert_same_rollouts(reference, compiled)
    assert reference[0].speed.std() > 0.1
