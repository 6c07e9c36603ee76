"""Benchmarks, printed as ratios of runs made in the same process (never asserted in tests).

1. The 22-vehicle Python-controlled ring loop through libsumo against the same loop through TraCI.
2. That libsumo loop's cost per step against SUMO stepping the same ring on its own (no Python control).
3. The classical Table II grid of the paper profile: wall time and simulated steps per second.
4. RL environment throughput: the twin VecEnv against SUMO environments in SubprocVecEnv, random actions and PPO.
5. The I-24 reader and car-following filter on a generated day file of 1 GB: MB/s, documents/s, peak memory.
"""

from __future__ import annotations

import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from carl_lib.config import Config, load_profile
from carl_lib.sim.control import FleetController
from carl_lib.sim.ring import make_fleet, neighbourhood
from carl_lib.sim.sumo_ring import SumoRing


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


def grid_timing(cfg: Config, n_seeds: int) -> dict:
    """Wall time of the classical grid (every method and penetration of the profile) with ``n_seeds`` seeds."""
    from carl_lib.controllers import CONTROLLERS
    from carl_lib.evaluation.grid import grid_tasks, run_grid

    classical = [m for m in cfg.rollout.methods if m in CONTROLLERS]
    tasks = grid_tasks(classical, cfg.rollout.penetrations, range(n_seeds))
    with tempfile.TemporaryDirectory(prefix="carl_bench_") as out:
        timing = run_grid(cfg, tasks, Path(out), progress=False)
    timing["n_rollouts"] = len(tasks)
    return timing


def i24_timing(target_mb: float) -> None:
    """Reader + filter on a generated stand-in day of ``target_mb``: MB/s, documents/s, peak memory."""
    from carl_lib.i24.bench import measure, tiled_day

    with tempfile.TemporaryDirectory(prefix="carl_i24_bench_") as tmp:
        day = Path(tmp) / "day.json"
        info = tiled_day(day, target_mb)
        r = measure(day, Path(tmp) / "samples.parquet")
    mb = info["bytes"] / 1e6
    print(
        f"I-24 reader + filter on a {mb:.0f} MB stand-in day ({info['documents']} documents, {r['points']} points): "
        f"{r['seconds']:.0f} s, {mb / r['seconds']:.1f} MB/s (goal >= 30), {info['documents'] / r['seconds']:.0f} "
        f"documents/s, peak memory {r['peak_rss_mb']:.0f} MB (goal < 2048), {r['samples']} samples"
    )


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


def main(steps: int = 3000, profile: str = "paper", grid_seeds: int = 1, i24_mb: float = 1024.0) -> int:
    warnings.filterwarnings("ignore", message="no behavioural-cloning model")
    cfg = load_profile(profile)
    # interleaved repeats, best of three: the machine's noise only ever adds time
    lib, traci, own = (
        min(r)
        for r in zip(
            *[
                (
                    controlled_loop_seconds(cfg, steps, "libsumo"),
                    controlled_loop_seconds(cfg, max(steps // 10, 200), "traci"),
                    sumo_only_seconds(cfg, steps),
                )
                for _ in range(3)
            ]
        )
    )
    print(f"ring loop, 22 vehicles, Python control: libsumo {lib * 1e6:.0f} us/step, TraCI {traci * 1e6:.0f} us/step")
    print(f"  libsumo is {traci / lib:.1f}x faster than TraCI (goal: >= 50x)")
    print(
        f"  SUMO stepping on its own: {own * 1e6:.0f} us/step; Python-controlled libsumo loop costs "
        f"{lib / own:.2f}x that (goal: <= 3x)"
    )
    if grid_seeds:
        t = grid_timing(cfg, grid_seeds)
        full = t["wall_s"] * cfg.rollout.n_seeds / grid_seeds
        print(
            f"classical grid, {t['n_rollouts']} rollouts of {cfg.rollout.total_steps} steps ({grid_seeds} seed): "
            f"{t['wall_s']:.0f} s wall on {t['workers']} workers, {t['steps_per_s']:.0f} simulated steps/s; "
            f"{cfg.rollout.n_seeds} seeds take about {full / 60:.1f} min (goal: <= 15 min)"
        )
    print(f"congestion classifier: {classifier_call_us(cfg):.1f} us per call (one RV, one step)")
    rl_throughput(cfg)
    if i24_mb:
        i24_timing(i24_mb)
    return 0
