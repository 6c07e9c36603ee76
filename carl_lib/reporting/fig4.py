"""Fig. 4: speed over time of the RL RVs at 5 % under long perturbations, and the stabilisation numbers."""

from __future__ import annotations

import numpy as np
import pandas as pd

from carl_lib.config import Config

METHODS = ("wu", "ours_efficiency", "ours_safety", "wu_authors", "ours_authors_efficiency", "ours_authors_safety")
"""This replication's RL RVs and the authors' own policies, at 5 %."""


def fig4_config(cfg: Config) -> Config:
    """The profile with Fig. 4's run: long warm-up, perturbations and metric window over the long window."""
    f = cfg.fig4
    return cfg.replace(
        ring={"warmup_steps": f.warmup_steps},
        perturbation={"start_step": f.perturbation_start_step, "end_step": f.perturbation_end_step},
        rollout={
            "total_steps": f.total_steps,
            "window_start_step": f.perturbation_start_step,
            "window_end_step": f.perturbation_end_step,
            "n_seeds": f.n_seeds,
            "trajectory": "none",
        },
    )


def stabilisation_step(
    steps: np.ndarray, spread: np.ndarray, after_step: int, threshold: float, hold_steps: int
) -> int | None:
    """First step after ``after_step`` from which the speed spread across vehicles stays below ``threshold`` for
    ``hold_steps``; None if it never does."""
    steps, spread = np.asarray(steps), np.asarray(spread)
    below = (spread < threshold) & (steps >= after_step)
    every = steps[1] - steps[0] if len(steps) > 1 else 1
    hold = max(1, int(np.ceil(hold_steps / every)))
    for i in np.flatnonzero(below):
        if i + hold <= len(below) and below[i : i + hold].all():
            return int(steps[i])
    return None


def summarise_run(result: dict, cfg: Config) -> dict:
    """Stabilisation time (absolute s), mean speed from then to the perturbations, mean and temporal std of the
    mean speed during them, for one rollout's ``metrics.json``."""
    f, dt = cfg.fig4, cfg.ring.step_s
    s = result["speed_series"]
    steps, mean, spread = np.array(s["step"]), np.array(s["mean_mps"]), np.array(s["std_mps"])
    stable = stabilisation_step(steps, spread, f.warmup_steps, f.stable_std_mps, f.stable_hold_steps)
    perturbed = (steps >= f.perturbation_start_step) & (steps < f.perturbation_end_step)
    settling = (steps >= (stable if stable is not None else f.warmup_steps)) & (steps < f.perturbation_start_step)
    return {
        "stabilised_s": stable * dt if stable is not None else float("nan"),
        "speed_stabilising_mps": float(mean[settling].mean()) if settling.any() else float("nan"),
        "speed_perturbed_mps": float(mean[perturbed].mean()),
        "std_perturbed_mps": float(mean[perturbed].std()),
    }


def aggregate(results: list[dict], cfg: Config, methods=METHODS) -> tuple[dict[str, dict], pd.DataFrame]:
    """Fig. 4 from the long rollouts' ``metrics.json``: per method the time axis (s) and the mean and std across
    rollouts of the ring's mean speed, and a table of the per-run stabilisation numbers averaged over runs."""
    curves, rows = {}, []
    for method in methods:
        runs = [r for r in results if r["method"] == method]
        t = np.array(runs[0]["speed_series"]["step"]) * cfg.ring.step_s
        speeds = np.array([r["speed_series"]["mean_mps"] for r in runs])
        curves[method] = {"t_s": t, "mean_mps": speeds.mean(axis=0), "std_mps": speeds.std(axis=0)}
        per_run = pd.DataFrame([summarise_run(r, cfg) for r in runs])
        rows.append({"method": method, **per_run.mean().to_dict()})
    return curves, pd.DataFrame(rows).set_index("method")
