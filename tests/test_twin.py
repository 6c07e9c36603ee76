"""The NumPy twin reproduces the SUMO ring: same seed, same initial state, same noise draws; its rollouts keep
positions on arcs as SUMO does and equal SUMO's bit for bit, fuel aside."""

import numpy as np
import pytest

from carl_lib.config import load_profile
from carl_lib.controllers import CONTROLLERS, ControllerSpec
from carl_lib.evaluation.rollout import simulate

pytestmark = pytest.mark.sumo


@pytest.fixture(scope="module")
def cfg():
    return load_profile("smoke").replace(
        ring={"warmup_steps": 1000},
        perturbation={"start_step": 1500, "end_step": 2500},
        rollout={"total_steps": 3000, "window_start_step": 1500, "window_end_step": 2500},
    )


def first_divergence(a, b, tol):
    bad = np.argwhere(np.abs(a - b) > tol)
    return None if not len(bad) else f"step {bad[0][0]}, vehicle {bad[0][1]}: {a[tuple(bad[0])]} vs {b[tuple(bad[0])]}"


def assert_equivalent(cfg, method, penetration, perturb):
    """Every step's positions, speeds, gaps, perturbations and fuel rates equal SUMO's bit for bit."""
    sumo = simulate(cfg, method, penetration, 7, perturb=perturb, backend="libsumo")
    twin = simulate(cfg, method, penetration, 7, perturb=perturb, backend="twin")
    for key in ("travelled", "speed", "gap", "leader_speed", "perturbed", "fuel_mg_per_s"):
        ours, theirs = getattr(twin, key), getattr(sumo, key)
        where = first_divergence(theirs.astype(float), ours.astype(float), 0.0)
        assert np.array_equal(ours, theirs), f"{method}: {key} differs first at {where}"
    assert (sumo.fuel_mg_per_s == 0).any()  # coasting covered
    assert sumo.speed.std() > 0.1  # the runs are not trivially still


def test_idm_only_with_perturbations(cfg):
    assert_equivalent(cfg, "idm", 0.0, perturb=True)


@pytest.mark.parametrize("method, penetration", [("fs", 0.05), ("piws", 0.2), ("bcm", 0.4), ("lacc", 0.6)])
def test_each_classical_controller(cfg, method, penetration):
    assert_equivalent(cfg, method, penetration, perturb=False)


def test_random_action_rv_with_perturbations(cfg):
    rng = np.random.default_rng(11)
    actions = rng.uniform(-3, 3, size=(cfg.rollout.total_steps, 4))

    def random_action(nb, params, memory, dt):
        a = actions[memory % len(actions), : len(nb.speed)]
        return a, memory + 1

    CONTROLLERS["random_test"] = ControllerSpec(random_action, init_memory=lambda n, p: 0)
    try:
        assert_equivalent(cfg, "random_test", 0.2, perturb=True)
    finally:
        CONTROLLERS.pop("random_test")


def test_divergence_is_named():
    a = np.zeros((5, 3))
    b = a.copy()
    b[3, 2] = 1.0
    assert first_divergence(a, b, 1e-4) == "step 3, vehicle 2: 0.0 vs 1.0"


def test_twin_backend_rollout_matches_sumo_metrics(cfg):
    """One cell on both backends, perturbed: TTC, DRAC and throughput equal, fuel economy to round-off."""
    from carl_lib.evaluation.rollout import rollout_metrics

    for method, penetration in [("idm", 0.0), ("piws", 0.2)]:
        sumo = rollout_metrics(cfg, simulate(cfg, method, penetration, 3, backend="libsumo"))
        twin = rollout_metrics(cfg, simulate(cfg, method, penetration, 3, backend="twin"))
        for key in ("ttc_s", "drac_mps2", "throughput_vph"):
            assert twin[key] == sumo[key], (method, key)
        assert twin["fuel_economy_mpg"] == pytest.approx(sumo["fuel_economy_mpg"], rel=1e-12)
        assert np.isfinite(twin["fuel_economy_mpg"])


def test_the_training_twin_agrees_with_sumo_to_round_off(cfg, monkeypatch):
    """Training advances the unwrapped distance itself (its policies were trained so): the same rollout as the
    arc-keeping twin, and so as SUMO, to round-off over these 3,000 steps, but not bit for bit."""
    import carl_lib.evaluation.rollout as rollout
    from carl_lib.sim.twin_ring import TwinRing

    exact = simulate(cfg, "piws", 0.2, 7, perturb=True, backend="twin")
    monkeypatch.setattr(rollout, "make_backend", lambda ring, fleet, backend, steps, n=1: TwinRing(ring, n))
    unwrapped = simulate(cfg, "piws", 0.2, 7, perturb=True, backend="twin")
    assert first_divergence(exact.speed, unwrapped.speed, 1e-4) is None
    assert first_divergence(exact.travelled, unwrapped.travelled, 1e-3) is None
    assert not np.array_equal(exact.travelled, unwrapped.travelled)


def test_batched_twin_rollouts_equal_single_ones(cfg):
    """Seeds batched as rings side by side give each seed's rollout as if it ran alone."""
    from carl_lib.evaluation.rollout import profile_bc_model, simulate_batch

    batch = simulate_batch(cfg, "lacc", 0.4, [4, 5, 6], profile_bc_model(cfg), backend="twin")
    alone = simulate(cfg, "lacc", 0.4, 5, backend="twin")
    assert np.array_equal(batch[1].speed, alone.speed) and np.array_equal(batch[1].fuel_mg_per_s, alone.fuel_mg_per_s)
    assert batch[1].collisions == alone.collisions
    assert not np.array_equal(batch[0].speed, batch[1].speed)


def test_rings_of_different_penetrations_step_together_as_each_alone(cfg):
    """One method's penetrations batched side by side (as the twin grid runs them): each ring's rollout, fleet
    included, is the one it gives alone."""
    from carl_lib.evaluation.rollout import profile_bc_model, simulate_batch

    rings = [(0.05, 3), (0.4, 3), (0.4, 4)]
    shares, seeds = [p for p, _ in rings], [s for _, s in rings]
    batch = simulate_batch(cfg, "bcm", shares, seeds, profile_bc_model(cfg), backend="twin")
    assert [rec.fleet.n_rv for rec in batch] == [1, 9, 9]
    for rec, (share, seed) in zip(batch, rings):
        alone = simulate(cfg, "bcm", share, seed, backend="twin")
        assert np.array_equal(rec.fleet.is_rv, alone.fleet.is_rv)
        for key in ("travelled", "speed", "gap", "fuel_mg_per_s", "perturbed"):
            assert np.array_equal(getattr(rec, key), getattr(alone, key)), (share, seed, key)
        assert rec.collisions == alone.collisions
    assert not np.array_equal(batch[0].speed, batch[1].speed)  # same seed, other penetration: another rollout


def test_a_batch_needs_one_penetration_or_one_per_seed_and_one_method(cfg):
    from carl_lib.evaluation.rollout import simulate_batch
    from carl_lib.sim.ring import make_fleet
    from carl_lib.sim.twin_ring import stack_fleets

    with pytest.raises(ValueError, match="2 penetrations for 3 seeds"):
        simulate_batch(cfg, "bcm", [0.2, 0.4], [0, 1, 2], backend="twin")
    with pytest.raises(ValueError, match="share one method"):
        stack_fleets([make_fleet(22, 0.2, "bcm", "bcm"), make_fleet(22, 0.2, "fs", "fs")])


def test_rollouts_drawing_noise_in_blocks_equal_step_by_step_draws(cfg, monkeypatch):
    """A rollout's noise generator draws nothing but the noise: drawn in blocks, every seed's rollout is the one it
    is drawn step by step (a new draw from that generator would make this fail)."""
    import carl_lib.evaluation.rollout as rollout

    blocks = rollout.simulate_batch(cfg, "piws", 0.2, [3, 4], backend="twin")
    monkeypatch.setattr(rollout, "NOISE_BLOCK_STEPS", 1)
    steps = rollout.simulate_batch(cfg, "piws", 0.2, [3, 4], backend="twin")
    assert rollout.NOISE_BLOCK_STEPS == 1 and cfg.rollout.total_steps > 500  # blocks of 500 really had edges
    for b, s in zip(blocks, steps):
        assert np.array_equal(b.speed, s.speed) and np.array_equal(b.perturbed, s.perturbed)


def test_sumo_backend_refuses_a_batch(cfg):
    from carl_lib.evaluation.rollout import simulate_batch

    with pytest.raises(ValueError, match="one ring per process"):
        simulate_batch(cfg, "idm", 0.0, [0, 1], backend="libsumo")


def test_batched_rings_call_the_bc_model_as_each_ring_alone(cfg):
    """The BC model sees the rows a ring alone would give it (a batched matrix product may round differently)."""
    from carl_lib.evaluation.rollout import simulate_batch

    def recording_model(calls):
        def model(gap, speed, leader_speed):
            calls.append(len(gap))
            return np.tanh(np.stack([gap, speed, leader_speed], 1) @ np.array([0.3, -0.2, 0.1]))

        return model

    batched_calls, alone_calls = [], []
    batch = simulate_batch(cfg, "idm", 0.0, [1, 2], bc_model=recording_model(batched_calls), backend="twin")
    alone = simulate(cfg, "idm", 0.0, 2, bc_model=recording_model(alone_calls), backend="twin")
    assert alone_calls and set(alone_calls) <= set(batched_calls)
    assert batch[1].bc_calls == alone.bc_calls == sum(alone_calls)
    assert np.array_equal(batch[1].speed, alone.speed) and np.array_equal(batch[1].perturbed, alone.perturbed)


def test_the_twin_wraps_arcs_at_the_length_sumo_reads(tmp_path):
    """SUMO's arcs are as long as the network file says (six decimals), which for the sweep's rings is not L/4."""
    import dataclasses
    import re

    from carl_lib.sim.ring import sumo_lane_length
    from carl_lib.sim.sumo_ring import write_network

    ring = load_profile("paper").ring
    for length in (260.0, 22 / 0.070, 22 / 0.085, 22 / 0.100):  # the paper's ring, the sweep's densities
        sized = dataclasses.replace(ring, length_m=length)
        net = write_network(sized, tmp_path).read_text()
        lanes = {float(x) for x in re.findall(r'<lane [^>]*length="([0-9.]+)"', net)}
        assert lanes == {sumo_lane_length(sized)}, length
    assert sumo_lane_length(dataclasses.replace(ring, length_m=22 / 0.070)) != 22 / 0.070 / 4


# -- the standing check: a grid on the twin runs a sample in SUMO too -------------------------------------------------
SHORT = {"total_steps": 1200, "window_start_step": 800, "window_end_step": 1200, "trajectory": "none"}


def short_twin(cfg, **rollout):
    return cfg.replace(
        ring={"warmup_steps": 600},
        perturbation={"start_step": 800, "end_step": 1200},
        rollout={**SHORT, "backend": "twin", **rollout},
    )


def test_a_twin_grid_checks_a_seed_of_every_cell_in_sumo(cfg, tmp_path):
    from carl_lib.evaluation.grid import SUMO_CHECK, Task, check_sample, load_metrics, run_grid

    tasks = [Task("idm", 0.0, s) for s in (0, 1)] + [Task("piws", p, s) for p in (0.05, 0.2) for s in (2, 1)]
    assert check_sample(tasks, 1) == [Task("idm", 0.0, 0), Task("piws", 0.05, 1), Task("piws", 0.2, 1)]
    timing = run_grid(short_twin(cfg), tasks, tmp_path / "grid", workers=2, progress=False)
    assert timing["sumo_check"]["compared"] == 3
    sumo = load_metrics(check_sample(tasks, 1), tmp_path / "grid" / SUMO_CHECK)
    assert all(m["identity"]["parameters"]["rollout"].get("backend") is None for m in sumo)  # SUMO's, not twin's
    assert not (tmp_path / "grid" / SUMO_CHECK / "piws" / "p05" / "seed_2").exists()  # a sample, not the grid
    again = run_grid(short_twin(cfg, sumo_check_seeds=0), tasks, tmp_path / "grid", workers=2, progress=False)
    assert again["rollouts_run"] == 0 and "sumo_check" not in again  # the check's count is not the rollouts' identity


def test_grids_of_other_profiles_in_one_pool_are_each_their_own_grid(cfg, tmp_path):
    from carl_lib.evaluation.grid import SUMO_CHECK, Grid, Task, load_metrics, run_grid, run_grids

    tasks = [Task("fs", 0.2, s) for s in (0, 1)] + [Task("idm", 0.0, 0)]
    one, other = short_twin(cfg), short_twin(cfg).replace(perturbation={"intensity_range_mps2": (-1.0, 1.0)})
    together = run_grids([Grid(one, tasks, tmp_path / "a"), Grid(other, tasks, tmp_path / "b")], 2, progress=False)
    assert [t["rollouts_run"] for t in together] == [3, 3] and all(t["sumo_check"]["compared"] == 2 for t in together)
    apart = run_grid(other, tasks, tmp_path / "b_alone", workers=2, progress=False)
    assert apart["sumo_check"]["compared"] == 2
    for k in ("b", "b_alone"):
        assert (tmp_path / k / SUMO_CHECK / "fs" / "p20" / "seed_0" / "metrics.json").is_file()
    strip = lambda ms: [{k: v for k, v in m.items() if k != "identity"} for m in ms]  # noqa: E731
    assert strip(load_metrics(tasks, tmp_path / "b")) == strip(load_metrics(tasks, tmp_path / "b_alone"))
    assert strip(load_metrics(tasks, tmp_path / "a")) != strip(load_metrics(tasks, tmp_path / "b"))  # its own profile


def test_grids_in_one_pool_need_folders_of_their_own(cfg, tmp_path):
    from carl_lib.evaluation.grid import Grid, Task, run_grids

    assert run_grids([]) == []
    tasks = [Task("fs", 0.2, 0)]
    with pytest.raises(ValueError, match="folders of their own"):
        run_grids([Grid(short_twin(cfg), tasks, tmp_path / "g"), Grid(short_twin(cfg), tasks, tmp_path / "g")])
    assert not (tmp_path / "g" / "fs").exists()  # refused before anything ran


@pytest.mark.parametrize(
    "module, method, metric",
    [
        ("broken_twin", "fs_on_a_broken_twin", "fuel_economy_mpg"),  # fuel 1 % high, on both loops
        ("late_twin", "fs_one_step_late", "ttc_s"),  # the kernel's controller one step late
    ],
)
def test_a_twin_that_drifts_from_sumo_stops_the_grid_and_names_the_rollout(cfg, tmp_path, module, method, metric):
    """A twin broken on purpose (``tests/broken_twin.py``, ``tests/late_twin.py``, imported by the workers as a
    method's module): the standing check stops the grid and names the rollout and the metric."""
    import importlib
    import sys

    from carl_lib.controllers import CONTROLLERS
    from carl_lib.evaluation.grid import Task, TwinDriftError, run_grid, twin_differences

    sys.modules.pop(module, None)
    broken = importlib.import_module(module)
    try:
        tasks = [Task(method, 0.2, s) for s in (0, 1)]
        with pytest.raises(TwinDriftError, match=rf"{method} 0.2 seed 0: (.*; )?{metric}: twin"):
            run_grid(short_twin(cfg), tasks, tmp_path / "grid", workers=2, progress=False)
    finally:
        broken.mend()
        CONTROLLERS.pop(method)
        sys.modules.pop(module, None)
    from carl_lib.evaluation.metric_registry import METRICS

    same = {**{name: 1.0 for name in METRICS}, "ttc_s": 2.0, "fuel_economy_mpg": 10.0, "collisions": 0}
    assert twin_differences(same, dict(same)) == []
    assert twin_differences({**same, "fuel_economy_mpg": 10.0 + 1e-13}, same) == []  # round-off
    assert twin_differences({**same, "fuel_economy_mpg": 10.0 + 1e-9}, same) != []
    assert twin_differences({**same, "ttc_s": 2.0 + 1e-12}, same) == ["ttc_s: twin 2.000000000001, SUMO 2.0"]
    assert twin_differences({**same, "collisions": 1}, same) == ["collisions: twin 1, SUMO 0"]
    # metrics.json writes what is not finite (an RV that never closes up: TTC infinite) as null
    assert twin_differences({**same, "ttc_s": None}, {**same, "ttc_s": None}) == []
    assert twin_differences({**same, "ttc_s": None}, same) == ["ttc_s: twin None, SUMO 2.0"]
    assert twin_differences(same, {**same, "fuel_economy_mpg": None}) == ["fuel_economy_mpg: twin 10.0, SUMO None"]
