"""What makes the authors' safety leader drive: its rollouts under one changed condition at a time.

Each condition changes one thing against the profile's evaluation (in the ``original`` profile, as the authors
evaluated: their observation conventions and classifier input with Z = 50 m, mean actions, their perturbations,
FLOW's even start, SUMO's IDM as the speed cap, no hold of a safety leader): the zone of the deployed code (55 m),
a bunched start, sampled actions, no perturbations, the observation order as the paper writes it, a
larger minimum gap, the Krauss cap of the paper profile, the free-flow hold of their last commit (which held
safety leaders too). Rollouts run in SUMO through the rollout engine; the table gives the ring's mean speed and
the safety metrics per condition.
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd

from carl_lib.config import Config
from carl_lib.evaluation.rollout import rollout_metrics, simulate

CONDITIONS: dict[str, dict] = {
    "the profile's evaluation": {},
    "zone 55 m (the deployed code's value)": {"authors": {"zone_m": 55.0}},
    "bunched start (the 50 m the RL reset asks for)": {"ring": {"bunching_m": 50.0}},
    "sampled actions (RLlib 0.8)": {"rl": {"evaluation_actions": "sample"}},
    "no perturbations": {"perturb": False},
    "observation order as the paper writes it [v, dp, dv]": {"authors": {"leader_obs_order": "paper"}},
    "safe-speed cap keeps 2.5 m (SUMO's default minGap)": {"failsafe": {"min_gap_m": 2.5}},
    "Krauss safe-speed cap (the paper profile's)": {"failsafe": {"model": "krauss"}},
    "free-flow hold of their last commit (0.60, safety leaders too)": {
        "rl": {"hold_safety_leaders": True, "free_flow_hold_factor": 0.6, "platoon_hold_factor": 0.7}
    },
}
"""Condition -> the profile keys it changes (``perturb``: whether HVs are perturbed)."""


def condition_rows(
    cfg: Config,
    method: str = "ours_authors_safety",
    penetration: float = 0.05,
    seeds: range | None = None,
    conditions: dict[str, dict] = CONDITIONS,
    workers: int = 1,
) -> pd.DataFrame:
    """Mean over ``seeds`` of the ring's mean speed in the metric window, the RV's mean gap there, TTC, DRAC,
    fuel economy and throughput, per condition; the rollouts in ``workers`` processes (the same numbers)."""
    seeds = range(cfg.authors.condition_seeds) if seeds is None else seeds
    jobs = {}
    for name, change in conditions.items():
        change = dict(change)
        perturb = change.pop("perturb", True)
        run_cfg = cfg.replace(**change) if change else cfg
        jobs[name] = [(run_cfg.to_dict(), method, penetration, seed, perturb) for seed in seeds]
    if workers > 1:
        from carl_lib.evaluation.methods import registering_modules
        from carl_lib.parallel import process_pool

        with process_pool(min(workers, sum(map(len, jobs.values()))), registering_modules({method})) as pool:
            futures = {name: [pool.submit(condition_rollout, *job) for job in js] for name, js in jobs.items()}
            results = {name: [f.result() for f in fs] for name, fs in futures.items()}
    else:
        results = {name: [condition_rollout(*job) for job in js] for name, js in jobs.items()}
    rows = []
    for name, per_seed in results.items():
        frame = pd.DataFrame(per_seed)
        rows.append(
            {"condition": name, **frame.mean().to_dict(), "ring_speed_std_mps": float(np.std(frame.ring_speed_mps))}
        )
    return pd.DataFrame(rows).set_index("condition")


def condition_rollout(cfg_dict: dict, method: str, penetration: float, seed: int, perturb: bool) -> dict:
    """One rollout of a condition: the ring's mean speed and the RV's mean gap in the metric window, the safety,
    fuel and throughput metrics."""
    from carl_lib.config import from_dict

    run_cfg = from_dict(cfg_dict)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = simulate(run_cfg, method, penetration, seed, perturb=perturb)
    m = rollout_metrics(run_cfg, rec)
    window = rec.rows(run_cfg.rollout.window_start_step, run_cfg.rollout.window_end_step)
    return {
        "ring_speed_mps": float(rec.speed[window].mean()),
        "rv_gap_m": float(rec.gap[window][:, rec.fleet.is_rv].mean()),
        "ttc_s": m["ttc_s"],
        "drac_mps2": m["drac_mps2"],
        "fuel_economy_mpg": m["fuel_economy_mpg"],
        "throughput_vph": m["throughput_vph"],
    }
