"""Notebook 02, Fig. 1: the samples' accelerations against the IDM ring's."""

from __future__ import annotations

import warnings

import numpy as np

from carl_lib import products
from carl_lib.config import Config
from carl_lib.stages.stage import Stage

STAGE = Stage(products.HISTOGRAM, products=(), requires=("samples",))


def ring_idm_accelerations(cfg: Config, progress: bool = True) -> dict[float, np.ndarray]:
    """Realised accelerations of 22 IDM vehicles with noise, no perturbations, per density (veh/km)."""
    from carl_lib.evaluation.rollout import simulate
    from carl_lib.progress import progress_bar as tqdm

    c = cfg.histogram
    lo, hi = c.window_steps
    out = {}
    jobs = [(d, s) for d in c.densities_veh_per_km for s in range(c.seeds)]
    for density, seed in tqdm(jobs, desc="IDM rings", disable=not progress):
        length = cfg.ring.n_vehicles / density * 1000.0
        run_cfg = cfg.replace(
            ring={"length_m": length}, rollout={"total_steps": hi, "window_start_step": lo, "window_end_step": hi}
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rec = simulate(run_cfg, "idm", 0.0, seed, perturb=False, record_from=lo)
        accel = np.diff(rec.speed, axis=0) / cfg.ring.step_s
        out.setdefault(density, []).append(accel.ravel())
    return {d: np.concatenate(v) for d, v in out.items()}
