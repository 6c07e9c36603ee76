"""Benchmarks, printed as ratios of runs made in the same process (never asserted in tests).

1. The 22-vehicle Python-controlled ring loop through libsumo against the same loop through TraCI.
2. That libsumo loop's cost per step against SUMO stepping the same ring on its own (no Python control).
   Where the loop's microseconds go: reading the state, the fleet's control, setting speeds, SUMO's step; and the
   floor of the libsumo calls themselves (set the speeds, step, fetch the subscriptions) with no control.
3. The classical Table II grid of the paper profile on the twin backend (all its seeds) and on SUMO (one and two seeds,
   extrapolated): wall time, the ratio, and how far the twin's metrics lie from SUMO's, rollout by rollout; what
   SUMO's standing check adds to the twin's grid. One 10-seed cell in one process (the compiled twin kernel cold
   and warm against SUMO's rollouts one after another), through the grid, and through the command line.
4. RL environment throughput: the twin VecEnv against SUMO environments in SubprocVecEnv, random actions and PPO;
   PPO training steps/s per core of each setting on the twin, and what the original budgets take on 2 cores.
5. The I-24 reader and car-following filter on generated days of three sizes: against ijson's parse alone, and
   their peak memory.
6. What the pinned numeric platform costs: the kernel-sensitive work (a BC-model fit, a classifier fit, PPO
   updates) in a process on the pinned kernels against one on the CPU's native kernels.
7. Each notebook's time in the latest run of the profile and of the smoke profile, beside the run before.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from carl_lib.config import Config, load_profile
from carl_lib.reporting.tables import PAPER_METRICS
from carl_lib.sim.control import FleetController
from carl_lib.sim.ring import make_fleet, neighbourhood
from carl_lib.sim.sumo_ring import SumoRing

GOALS = {
    "paper_min": 20.0,
    "smoke_min": 1.5,
    "twin_grid": 100.0,
    "twin_cell": 100.0,
    "twin_cell_cli": 30.0,
    "paper_artifacts_gb": 2.0,
}
"""The whole paper's goals on 2 cores: the paper and smoke profiles end to end (minutes, at most; install aside),
the twin against SUMO on the classical Table II grid, on one 10-seed cell in one process and through the command
line (at least), the paper profile's artifacts (GB, at most); the I-24 filter's are :data:`I24_GOALS`."""


def run_minutes(profile: str) -> tuple[float | None, str]:
    """Minutes of the latest recorded run of ``profile`` that ran every notebook (their times added up), and
    when it started."""
    from carl_lib.notebooks import NOTEBOOKS_DIR, RUNS_DIR
    from carl_lib.timings import read_runs, timings_path

    every = {p.stem for p in NOTEBOOKS_DIR.glob("[0-9][0-9]_*.ipynb")}
    whole = [r for r in read_runs(timings_path(RUNS_DIR / profile)) if every <= set(r["notebooks"])]
    if not whole:
        return None, "no run of every notebook recorded"
    return sum(whole[-1]["notebooks"].values()) / 60, f"the run of every notebook at {whole[-1]['started']}"


def folder_gb(folder: Path) -> float | None:
    """Bytes under ``folder`` in GB (None: no folder)."""
    if not folder.is_dir():
        return None
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file()) / 1e9


def goals_table(measured: dict) -> list[str]:
    """Each goal of the whole paper beside its measure from this run (or the latest recorded run)."""
    from carl_lib.artifacts import artifacts_root

    def line(what, value, goal, unit, at_most):
        if value is None:
            return f"  {what}: not measured (goal: {'<=' if at_most else '>='} {goal:g}{unit})"
        met = value <= goal if at_most else value >= goal
        verdict = "met" if met else "NOT MET"
        return f"  {what}: {value:.2f}{unit} (goal: {'<=' if at_most else '>='} {goal:g}{unit}) {verdict}"

    lines = ["goals of the whole paper on 2 cores:"]
    for profile, key in (("paper", "paper_min"), ("smoke", "smoke_min")):
        minutes, which = run_minutes(profile)
        lines.append(line(f"{profile} profile end to end ({which})", minutes, GOALS[key], " min", True))
    lines.append(
        line(
            "paper profile's artifacts", folder_gb(artifacts_root() / "paper"), GOALS["paper_artifacts_gb"], " GB", True
        )
    )
    lines.append(
        line("twin / SUMO, classical Table II grid", measured.get("twin_grid"), GOALS["twin_grid"], "x", False)
    )
    lines.append(
        line("twin / SUMO, one 10-seed cell in one process", measured.get("twin_cell"), GOALS["twin_cell"], "x", False)
    )
    cli = measured.get("twin_cell_cli")
    lines.append(line("twin / SUMO, one 10-seed cell, command line", cli, GOALS["twin_cell_cli"], "x", False))
    i24 = measured.get("i24") or {"ratios": {}, "peaks": {}}
    for (n, mb), ratio in i24["ratios"].items():
        goal = I24_GOALS["throughput_1gb" if mb >= 1000 else "throughput_small"]
        lines.append(line(f"I-24 filter / ijson's parse, {n}-minute day ({mb:.0f} MB)", ratio, goal, "x", False))
    if i24["peaks"]:
        lines.append(
            line(
                "I-24 filter's peak memory, largest day", max(i24["peaks"].values()), I24_GOALS["peak_mb"], " MB", True
            )
        )
    if 1 in i24["peaks"] and 4 in i24["peaks"]:
        growth = i24["peaks"][4] / i24["peaks"][1]
        lines.append(line("I-24 peak memory, 4-minute / 1-minute day", growth, I24_GOALS["peak_growth"], "x", True))
    return lines


def controlled_loop_seconds(cfg: Config, steps: int, backend: str) -> float:
    """Seconds per step of the full loop: read state, IDM fleet control in numpy, set speeds, step SUMO."""
    fleet = make_fleet(cfg.ring.n_vehicles, 0.0, "idm")
    ctrl = FleetController(cfg, fleet, np.random.default_rng(0))
    with SumoRing(cfg.ring, fleet, backend=backend, max_steps=steps + 1) as sim:
        state = sim.reset()
        start = time.perf_counter()
        for step in range(steps):
            accel, _ = ctrl.accelerations(step, neighbourhood(state, cfg.ring))
            state = sim.step(accel)
        return (time.perf_counter() - start) / steps


def sumo_only_seconds(cfg: Config, steps: int) -> float:
    """Seconds per step of SUMO advancing the same ring with its own car-following model, nothing from Python."""
    fleet = make_fleet(cfg.ring.n_vehicles, 0.0, "idm")
    with SumoRing(cfg.ring, fleet, max_steps=steps + 1) as sim:
        sim.reset()
        for vid in fleet.ids:
            sim._sim.vehicle.unsubscribe(vid)
        step = sim._sim.simulationStep
        start = time.perf_counter()
        for _ in range(steps):
            step()
        return (time.perf_counter() - start) / steps


def libsumo_floor_seconds(cfg: Config, steps: int) -> float:
    """Seconds per step of the libsumo calls a Python-controlled loop cannot avoid, with no control at all: set
    every vehicle's speed, step, fetch the subscribed variables (road, lane position, speed, fuel)."""
    fleet = make_fleet(cfg.ring.n_vehicles, 0.0, "idm")
    ctrl = FleetController(cfg, fleet, np.random.default_rng(0))
    warm = 300  # a moving ring, as the loops above step it (the ring starts at rest in the paper profile)
    with SumoRing(cfg.ring, fleet, max_steps=steps + warm + 1) as ring:
        state = ring.reset()
        for k in range(warm):
            state = ring.step(ctrl.accelerations(k, neighbourhood(state, cfg.ring))[0])
        sim = ring._sim
        set_speed, step, fetch = sim.vehicle.setSpeed, sim.simulationStep, sim.vehicle.getAllSubscriptionResults
        speeds = list(zip(fleet.ids, state.speed.tolist()))
        start = time.perf_counter()
        for _ in range(steps):
            for vid, v in speeds:
                set_speed(vid, v)
            step()
            fetch()
        return (time.perf_counter() - start) / steps


def loop_breakdown(cfg: Config, steps: int) -> dict[str, float]:
    """Microseconds per step of each part of the libsumo loop: read state, control, set speeds, SUMO's step."""
    from carl_lib.sim.ring import next_speed

    fleet = make_fleet(cfg.ring.n_vehicles, 0.0, "idm")
    ctrl = FleetController(cfg, fleet, np.random.default_rng(0))
    parts = dict.fromkeys(("read state", "neighbourhood + control", "set speeds", "SUMO step"), 0.0)
    clock = time.perf_counter
    with SumoRing(cfg.ring, fleet, max_steps=steps + 1) as ring:
        state = ring.reset()
        sim = ring._sim
        for step in range(steps):
            t0 = clock()
            accel, _ = ctrl.accelerations(step, neighbourhood(state, cfg.ring))
            t1 = clock()
            for vid, v in zip(fleet.ids, next_speed(state.speed, accel, cfg.ring).tolist()):
                sim.vehicle.setSpeed(vid, v)
            t2 = clock()
            sim.simulationStep()
            t3 = clock()
            state = ring._read(step + 1, state)
            t4 = clock()
            for key, dt in zip(parts, (t4 - t3, t1 - t0, t2 - t1, t3 - t2)):
                parts[key] += dt
    return {k: v / steps * 1e6 for k, v in parts.items()}


def grid_timing(cfg: Config, n_seeds: int) -> dict:
    """Wall time of the classical grid (every method and penetration of the profile) with ``n_seeds`` seeds on the
    profile's backend, and the metrics of every rollout."""
    from carl_lib.controllers import CONTROLLERS
    from carl_lib.evaluation.grid import grid_tasks, load_metrics, run_grid

    classical = [m for m in cfg.rollout.methods if m in CONTROLLERS]
    tasks = grid_tasks(classical, cfg.rollout.penetrations, range(n_seeds))
    with tempfile.TemporaryDirectory(prefix="carl_bench_") as out:
        start = time.perf_counter()
        timing = run_grid(cfg, tasks, Path(out), progress=False)
        timing["pool_wall_s"] = time.perf_counter() - start  # the standing check included
        timing["metrics"] = load_metrics(tasks, Path(out))
    timing["n_rollouts"] = len(tasks)
    return timing


def relative_difference(value, reference) -> float:
    """|value - reference| / |reference|; 0 when both are equal (an infinite TTC is stored as null), inf when only
    one is finite or the reference is 0."""
    if value == reference:
        return 0.0
    if value is None or reference is None or reference == 0:
        return float("inf")
    return abs(value - reference) / abs(reference)


def grid_comparison(cfg: Config, sumo_seeds: int) -> float:
    """The classical grid as Table II runs it: the twin with the profile's seeds (a method's penetrations and seeds
    step side by side, which is where its speed comes from), SUMO with ``sumo_seeds`` of them and with one. SUMO's
    time for the profile's seeds is extrapolated from the difference, the cost of one more seed, so that the pool's
    start-up is counted once. Metrics are compared on the seeds both ran: a twin seed's rollout is the same batched
    or alone."""
    n_seeds = cfg.rollout.n_seeds
    sumo_seeds = max(1, min(sumo_seeds, n_seeds))
    on_sumo = cfg.replace(rollout={"backend": "libsumo"})
    sumo = grid_timing(on_sumo, sumo_seeds)
    twin = grid_timing(cfg.replace(rollout={"backend": "twin", "sumo_check_seeds": 0}), n_seeds)  # compared below
    if sumo_seeds in (1, n_seeds):
        sumo_full_s, how = sumo["wall_s"] * n_seeds / sumo_seeds, "scaled"
    else:
        one_s = grid_timing(on_sumo, 1)["wall_s"]
        per_seed = (sumo["wall_s"] - one_s) / (sumo_seeds - 1)
        sumo_full_s, how = sumo["wall_s"] + per_seed * (n_seeds - sumo_seeds), f"{per_seed:.0f} s a further seed"
    common = {(m["method"], m["penetration"], m["seed"]): m for m in twin["metrics"]}
    pairs = [(s, common[(s["method"], s["penetration"], s["seed"])]) for s in sumo["metrics"]]
    worst = {k: max(relative_difference(t[k], s[k]) for s, t in pairs) for k in PAPER_METRICS}
    within = sum(all(relative_difference(t[k], s[k]) <= 5e-3 for k in PAPER_METRICS) for s, t in pairs)
    dynamics = [k for k in PAPER_METRICS if k != "fuel_economy_mpg"]  # positions and speeds alone decide these
    equal = sum(all(t[k] == s[k] for k in dynamics) for s, t in pairs)
    measured = "measured" if sumo_seeds == n_seeds else f"extrapolated ({how})"
    print(
        f"classical grid, {twin['n_rollouts']} rollouts of {cfg.rollout.total_steps} steps ({n_seeds} seeds, "
        f"{twin['workers']} workers): twin {twin['wall_s']:.0f} s wall; SUMO {sumo['wall_s']:.0f} s for "
        f"{sumo_seeds} seeds, {sumo_full_s:.0f} s for {n_seeds} {measured}; the twin is "
        f"{sumo_full_s / twin['wall_s']:.1f}x faster (goal: >= {GOALS['twin_grid']:.0f}x)"
    )
    print(
        f"  rollouts with all four metrics within 0.5 % of SUMO's: {within} of {len(pairs)} (goal: all); with "
        f"{', '.join(dynamics)} equal to SUMO's: {equal} of {len(pairs)}; largest difference: "
        + ", ".join(f"{k} {v:.2g}" for k, v in worst.items())
    )
    return sumo_full_s / twin["wall_s"]


def cell_in_process(cfg: Config, profile: str, method: str = "fs", penetration: float = 0.05) -> float:
    """One Table II cell as notebook 07 runs it (the profile's BC model where notebook 03 made it), the profile's
    seeds, in this process: the compiled twin kernel stepping them side by side, cold (numba's cache loaded, or
    compiled where there is none) and warm, against SUMO's rollouts one after another. Returns SUMO / warm twin."""
    from carl_lib.evaluation.rollout import profile_bc_model, simulate, simulate_batch
    from carl_lib.stages.results import evaluation_config

    cfg, note = evaluation_config(cfg, profile, rl=False)
    seeds = list(range(cfg.rollout.n_seeds))
    r = cfg.rollout
    detail = (r.window_start_step - 1, r.window_end_step)  # what a grid records
    times = []
    for _ in range(2):
        start = time.perf_counter()
        simulate_batch(cfg, method, penetration, seeds, profile_bc_model(cfg), backend="twin", detail=detail)
        times.append(time.perf_counter() - start)
    start = time.perf_counter()
    for seed in seeds:
        simulate(cfg, method, penetration, seed, backend="libsumo")
    sumo_s = time.perf_counter() - start
    bc = "with" if note["perturbations"]["bc_model"] else "without (notebook 03 not run)"
    print(
        f"one Table II cell in one process ({method} {penetration:g}, {len(seeds)} seeds, {bc} the BC model): "
        f"twin kernel {times[0]:.2f} s cold, {times[1]:.2f} s warm; SUMO {sumo_s:.1f} s: {sumo_s / times[1]:.1f}x "
        f"warm, {sumo_s / times[0]:.1f}x cold (goal: >= {GOALS['twin_cell']:.0f}x)"
    )
    return sumo_s / times[1]


def cell_comparison(cfg: Config, method: str = "fs", penetration: float = 0.05) -> float:
    """One Table II cell, the profile's seeds, through the grid: on the twin (the seeds as rings of one process
    per worker) and in SUMO (a rollout per process), SUMO's standing check off: SUMO's wall time over the twin's."""
    from carl_lib.evaluation.grid import grid_tasks, run_grid

    tasks = grid_tasks([method], [penetration], range(cfg.rollout.n_seeds))
    walls = {}
    for backend in ("twin", "libsumo"):
        with tempfile.TemporaryDirectory(prefix="carl_bench_") as out:
            on = cfg.replace(rollout={"backend": backend, "sumo_check_seeds": 0})
            walls[backend] = run_grid(on, tasks, Path(out), progress=False)["wall_s"]
    ratio = walls["libsumo"] / walls["twin"]
    print(
        f"one Table II cell through the grid ({method} {penetration:g}, {len(tasks)} seeds): twin "
        f"{walls['twin']:.1f} s, SUMO {walls['libsumo']:.1f} s: {ratio:.1f}x"
    )
    return ratio


def cell_command_line(profile: str, method: str = "fs", penetration: float = 0.05) -> float:
    """One Table II cell, the profile's seeds, through ``python -m carl_lib rollout`` as a user types it (start-up,
    worker processes and writing counted; the standing check off, a profile of its own): SUMO's wall time over the
    twin's."""
    import subprocess
    import sys

    walls = {}
    with tempfile.TemporaryDirectory(prefix="carl_bench_") as tmp:
        yaml = Path(tmp) / "bench_cell.yaml"
        yaml.write_text(f"profile: bench_cell\nconfig:\n  base: {profile}\n  rollout:\n    sumo_check_seeds: 0\n")
        for backend in ("twin", "libsumo"):
            command = [sys.executable, "-m", "carl_lib", "rollout", "--profile", str(yaml), "--method", method]
            command += ["--penetration", str(penetration), "--backend", backend, "--out", str(Path(tmp) / backend)]
            start = time.perf_counter()
            subprocess.run(command, capture_output=True, check=True)
            walls[backend] = time.perf_counter() - start
    ratio = walls["libsumo"] / walls["twin"]
    print(
        f"one Table II cell through the command line ({method} {penetration:g}, standing check off): twin "
        f"{walls['twin']:.1f} s, SUMO {walls['libsumo']:.1f} s: {ratio:.1f}x (goal: >= {GOALS['twin_cell_cli']:.0f}x)"
    )
    return ratio


def standing_check_share(cfg: Config) -> None:
    """What SUMO's standing check (a seed of every cell also in SUMO) adds to the classical grid on the twin."""
    walls = {}
    for seeds in (0, cfg.rollout.sumo_check_seeds or 1):
        on = cfg.replace(rollout={"backend": "twin", "sumo_check_seeds": seeds})
        walls[seeds] = grid_timing(on, cfg.rollout.n_seeds)["pool_wall_s"]
    with_check = max(walls)
    print(
        f"SUMO's standing check on the classical grid: {walls[0]:.1f} s without, {walls[with_check]:.1f} s with "
        f"{with_check} seed a cell: {1 - walls[0] / walls[with_check]:.0%} of the grid's time"
    )


I24_DAY_MINUTES = (1, 4, 70)
"""The I-24 benchmark's days, in minutes of one simulated minute repeated (about 14.5 MB each): the 1- and 4-minute
days for memory's flatness, the 4-minute (about 60 MB) and 70-minute (about 1 GB) days for throughput."""
I24_GOALS = {"throughput_small": 0.7, "throughput_1gb": 1.0, "peak_mb": 1024.0, "peak_growth": 1.1}
"""The filter's throughput against ijson's parse alone (at least, below 1 GB and from 1 GB), its peak memory (at
most) and the 4-minute day's peak over the 1-minute day's (at most)."""


def i24_timing(minutes: tuple[int, ...] = I24_DAY_MINUTES) -> dict:
    """Reader + filter on generated stand-in days of each length: its throughput against ijson's parse alone of the
    same file, peak memory, and how memory grows with the day's length."""
    from carl_lib.i24.bench import measure, parse_seconds, tiled_day

    peaks, ratios = {}, {}
    for n in minutes:
        with tempfile.TemporaryDirectory(prefix="carl_i24_bench_") as tmp:
            day = Path(tmp) / "day.json"
            info = tiled_day(day, 0.0, base_minutes=1.0, min_copies=n)  # one simulated minute, repeated: same density
            parse = parse_seconds(day)
            r = measure(day, Path(tmp) / "samples.parquet")
        mb = info["bytes"] / 1e6
        peaks[n] = r["peak_rss_mb"]
        ratios[(n, mb)] = parse / r["seconds"]
        goal = I24_GOALS["throughput_1gb" if mb >= 1000 else "throughput_small"]
        print(
            f"I-24 reader + filter, {n}-minute stand-in day, {mb:.0f} MB ({info['documents']} documents, "
            f"{r['points']} points): {r['seconds']:.1f} s; ijson alone parses it in {parse:.1f} s: the filter's "
            f"throughput is {parse / r['seconds']:.2f}x ijson's (goal: >= {goal}x); peak memory "
            f"{r['peak_rss_mb']:.0f} MB, its processes together (goal: <= {I24_GOALS['peak_mb']:.0f}; each one's own "
            f"peak: {r['own_mb']:.0f} and {r['worker_mb']:.0f} MB)"
        )
    if 1 in peaks and 4 in peaks:
        print(
            f"  peak memory of the 4-minute day / the 1-minute day: {peaks[4] / peaks[1]:.2f} "
            f"(goal: <= {I24_GOALS['peak_growth']})"
        )
    return {"ratios": ratios, "peaks": peaks}


def rl_throughput(cfg: Config, steps: int = 2000, ppo_steps: int = 8192) -> None:
    """Env steps/s of the twin VecEnv against SUMO in SubprocVecEnv (2 processes), random actions and PPO."""
    import torch
    from stable_baselines3 import PPO

    from carl_lib.rl.envs import TwinVecEnv, sumo_vec_env

    torch.set_num_threads(1)
    cfg = cfg.replace(rl={"horizon_steps": 1000}, ring={"warmup_steps": 500})
    envs = {
        "twin VecEnv (16 rings, 1 process)": lambda: TwinVecEnv(cfg, "wu", 0.05, n_rings=16),
        "SUMO SubprocVecEnv (2 processes)": lambda: sumo_vec_env(cfg.replace(rl={"n_rings": 2}), "wu", 0.05),
    }
    rates = {}
    for name, make in envs.items():
        env = make()
        env.reset()
        start = time.perf_counter()
        n = 0
        while n < steps * (8 if "twin" in name else 1):
            env.step(np.random.uniform(-3, 3, size=(env.num_envs, 1)))
            n += env.num_envs
        random_rate = n / (time.perf_counter() - start)
        model = PPO(
            "MlpPolicy",
            env,
            n_steps=max(64, ppo_steps // env.num_envs),
            batch_size=256,
            n_epochs=2,
            device="cpu",
            seed=0,
        )
        start = time.perf_counter()
        model.learn(total_timesteps=ppo_steps)
        ppo_rate = ppo_steps / (time.perf_counter() - start)
        env.close()
        rates[name] = (random_rate, ppo_rate)
        print(f"{name}: {random_rate:.0f} env steps/s with random actions, {ppo_rate:.0f} during PPO training")
    (tr, tp), (sr, sp) = rates.values()
    print(f"  twin / SUMO: {tr / sr:.1f}x with random actions, {tp / sp:.1f}x during PPO training (goal: >= 10x)")


def authors_checkpoint_steps() -> dict[str, tuple[str, float]]:
    """Training steps of each of the authors' evaluated checkpoints (facts §8), by policy, with its setting: the
    checkpoint their shipped model came from (its provenance) looked up in their training curve."""
    import json

    from carl_lib.authors.drivers import AUTHORS_DIR

    files = json.loads((AUTHORS_DIR / "provenance.json").read_text())["files"]
    curves = json.loads((AUTHORS_DIR / "curves.json").read_text())
    steps = {}
    for name, curve in curves.items():
        checkpoint = int(files[f"{name}.npz"]["checkpoint"].rsplit("_", 1)[1])
        setting = "wu" if name.startswith("wu") else name.split("_")[1] if name.endswith("leader") else "follower"
        steps[name] = (setting, curve["timesteps_total"][checkpoint - 1])  # iteration k's total, from 1
    return steps


def training_throughput(profile: str = "original", steps: int = 16384) -> None:
    """PPO steps/s per core of each setting on the twin (the profile's values and rings), and what the profile's
    budgets for the paper's twelve policies take on two cores (one policy per core, followers after leaders)."""
    import torch

    from carl_lib.congestion.classifier import StageClassifier
    from carl_lib.rl.training import PolicySpec, budgets, paper_policies, train

    torch.set_num_threads(1)
    cfg = load_profile(profile)
    classifier = StageClassifier.load(Path(__file__).parent / "pretrained" / "classifier.npz")
    specs = {
        "wu": PolicySpec("wu_p05", "wu", 0.05),
        "safety": PolicySpec("safety_leader", "safety", 0.05),
        "efficiency": PolicySpec("efficiency_leader", "efficiency", 0.05),
        "follower": PolicySpec("efficiency_follower_p20", "follower", 0.2, "efficiency_leader"),
    }
    rates = {}
    with tempfile.TemporaryDirectory(prefix="carl_train_bench_") as out:
        for setting, spec in specs.items():
            leader = None
            if spec.leader:
                from carl_lib.rl.policies import load_policy

                leader = load_policy(Path(out) / f"{spec.leader}.zip", cfg.rv.accel_bound_mps2)
            record = train(
                cfg, spec, Path(out), timesteps=steps, classifier=classifier, leader_policy=leader, progress=False
            )
            rates[setting] = record["timesteps"] / record["wall_s"]
    budget = budgets(cfg)
    total = sum(budget[s.setting] for s in paper_policies())
    core_seconds = sum(budget[s.setting] / rates[s.setting] for s in paper_policies())
    authors = authors_checkpoint_steps().values()
    authors_total = sum(steps for _, steps in authors)
    authors_core_seconds = sum(steps / rates[setting] for setting, steps in authors)
    print(
        "PPO training on the twin, steps/s per core: "
        + ", ".join(f"{k} {v:.0f}" for k, v in rates.items())
        + f"; on 2 cores the authors' evaluated checkpoints ({authors_total / 1e6:.1f} M steps for the twelve "
        f"policies) take about {authors_core_seconds / 2 / 3600:.2f} h (goal: <= 1 h), the {profile} profile's "
        f"budgets (each policy at its setting's largest, {total / 1e6:.1f} M steps) {core_seconds / 2 / 3600:.2f} h"
    )


def classifier_call_us(cfg: Config, calls: int = 5000) -> float:
    """Microseconds per single-input call of a congestion classifier of the profile's size (numpy forward)."""
    from carl_lib.congestion.classifier import StageClassifier

    rng = np.random.default_rng(0)
    sizes = [2 * cfg.congestion.max_rows, *cfg.congestion.hidden, 6]
    clf = StageClassifier(
        [rng.normal(size=(a, b)) for a, b in zip(sizes[:-1], sizes[1:])],
        [np.zeros(b) for b in sizes[1:]],
        np.zeros(sizes[0]),
        np.ones(sizes[0]),
        {},
    )
    x = rng.normal(size=(1, sizes[0]))
    start = time.perf_counter()
    for _ in range(calls):
        clf.predict(x)
    return (time.perf_counter() - start) / calls * 1e6


def platform_workload() -> dict[str, float]:
    """Seconds of the kernel-sensitive work in this process: a BC-model fit, a classifier fit, PPO updates."""
    import torch
    from stable_baselines3 import PPO

    from carl_lib.congestion.classifier import train as train_classifier
    from carl_lib.models.imitation import train_bc
    from carl_lib.rl.envs import TwinVecEnv

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 30, size=(20000, 3))
    y = 0.1 * (X[:, 2] - X[:, 1]) + rng.normal(0, 0.2, len(X))
    times = {}
    start = time.perf_counter()
    train_bc(X, y, epochs=5, seed=0, progress=False)
    times["bc_fit"] = time.perf_counter() - start
    cfg = load_profile("paper")
    Xc, yc = rng.normal(size=(6000, 2 * cfg.congestion.max_rows)), rng.integers(0, 6, 6000)
    start = time.perf_counter()
    train_classifier(Xc, yc, dataclasses.replace(cfg.congestion, epochs=5), seed=0, progress=False)
    times["classifier_fit"] = time.perf_counter() - start
    model = PPO("MlpPolicy", TwinVecEnv(cfg, "wu", 0.05, seed=0), n_steps=1024, batch_size=256, seed=0, device="cpu")
    start = time.perf_counter()
    model.learn(total_timesteps=16384)
    times["ppo_16k_steps"] = time.perf_counter() - start
    return times


def platform_cost(repeats: int = 2) -> None:
    """The pinned platform's time over the native one's for :func:`platform_workload`, in fresh processes (the
    kernels are chosen when the libraries load), interleaved, best of ``repeats``."""
    import json
    import os
    import subprocess
    import sys

    from carl_lib import numeric_platform

    if not numeric_platform.can_pin():
        print(f"numeric platform: this CPU does not run {numeric_platform.LEVEL}; nothing pinned, nothing to compare")
        return
    code = "import json, carl_lib.bench as b; print(json.dumps(b.platform_workload()))"
    best: dict[str, dict[str, float]] = {}
    for _ in range(repeats):
        for mode in ("pinned", "native"):
            env = {**os.environ, numeric_platform.OPT_OUT: mode}
            for name in (*numeric_platform.PINNED_KERNELS, *numeric_platform.PINNED_THREADS):
                env.pop(name, None)  # native: what the CPU and the libraries choose by themselves
            out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
            times = json.loads(out.stdout.strip().splitlines()[-1])
            best[mode] = {k: min(v, best.get(mode, {}).get(k, v)) for k, v in times.items()}
    parts = ", ".join(f"{k} {best['pinned'][k] / best['native'][k]:.2f}x" for k in best["pinned"])
    total = sum(best["pinned"].values()) / sum(best["native"].values())
    print(
        f"numeric platform pinned to {numeric_platform.LEVEL} against native kernels: {total:.2f}x the time ({parts})"
    )


def main(
    steps: int = 3000, profile: str = "paper", sumo_seeds: int = 2, i24_minutes: tuple[int, ...] = I24_DAY_MINUTES
) -> int:
    warnings.filterwarnings("ignore", message="no behavioural-cloning model")
    cfg = load_profile(profile)
    # interleaved repeats, best of three: the machine's noise only ever adds time
    lib, traci, own, floor = (
        min(r)
        for r in zip(
            *[
                (
                    controlled_loop_seconds(cfg, steps, "libsumo"),
                    controlled_loop_seconds(cfg, max(steps // 10, 200), "traci"),
                    sumo_only_seconds(cfg, steps),
                    libsumo_floor_seconds(cfg, steps),
                )
                for _ in range(3)
            ]
        )
    )
    print(f"ring loop, 22 vehicles, Python control: libsumo {lib * 1e6:.0f} us/step, TraCI {traci * 1e6:.0f} us/step")
    print(f"  libsumo is {traci / lib:.1f}x faster than TraCI (context: TraCI's own timing swings between runs)")
    print(
        f"  SUMO stepping on its own: {own * 1e6:.0f} us/step; Python-controlled libsumo loop costs "
        f"{lib / own:.2f}x that (goal: <= 2x)"
    )
    parts = loop_breakdown(cfg, steps)
    print("  where a libsumo step goes: " + ", ".join(f"{k} {v:.0f} us" for k, v in parts.items()))
    print(
        f"  the libsumo calls alone (set {cfg.ring.n_vehicles} speeds, step, fetch the subscriptions; no control): "
        f"{floor * 1e6:.0f} us/step, {floor / own:.2f}x SUMO's own step: no Python-controlled loop through libsumo's "
        "per-vehicle calls gets below that"
    )
    measured = {}
    if sumo_seeds:
        measured["twin_grid"] = grid_comparison(cfg, sumo_seeds)
        standing_check_share(cfg)
        measured["twin_cell"] = cell_in_process(cfg, profile)
        cell_comparison(cfg)
        measured["twin_cell_cli"] = cell_command_line(profile)
    print(f"congestion classifier: {classifier_call_us(cfg):.1f} us per call (one RV, one step)")
    rl_throughput(cfg)
    training_throughput(profile="original" if profile == "paper" else profile)  # the original's budgets
    if i24_minutes:
        measured["i24"] = i24_timing(tuple(i24_minutes))
    platform_cost()
    from carl_lib.notebooks import RUNS_DIR
    from carl_lib.timings import comparison, timings_path

    for name in dict.fromkeys((profile, "smoke")):
        print(f"{name}: " + "\n".join(comparison(timings_path(RUNS_DIR / name))))
    print("\n".join(goals_table(measured)))
    return 0
