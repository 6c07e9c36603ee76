"""Table II's metrics on FLOW's own runs (the authors' environment code over SUMO 1.28; ``tests/data/flow_reference``),
by the suite's metric code: the column FLOW in ``figures/table2_compare.*``.

Only the IDM* ring has per-vehicle trajectories of every seed (three); its TTC and DRAC are vehicle 0's worst case
(the original's scope), the DRAC without the factor 2 (the original's), throughput from lap counts, fuel economy by
SUMO's HBEFA3 (:mod:`carl_lib.sim.fuel`) on FLOW's speeds, with each step's acceleration from two of them, as
SUMO evaluates it. The RL runs have per-vehicle data for one seed each, and Wu's seed 0 is the one the original's
shock loop broke (three vehicles left braking), so they give no row.

The authors' three 5 % policies are compared window by window instead (:func:`window_table`): the mean ring
speed, the RV's speed and gap, the classifier's stages and the free-flow hold's share of steps, of our rollouts
against FLOW's seed range (``flow_windows.json``). Seeds cannot match across two simulators, so a quantity of ours
(its mean over our seeds) must lie within FLOW's seed range, widened on each side by half that range's width
(windows with perturbations vary by seed) and a floor that absorbs what the two rings cannot share (FLOW's 0.4 m of
junction lanes, its 0.1 m internal lanes on which SUMO drives every vehicle).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from carl_lib.config import REPO_ROOT, Config, load_profile
from carl_lib.evaluation import metrics as m
from carl_lib.sim.fuel import hbefa3_fuel_mg_per_s

FLOW_REFERENCE = REPO_ROOT / "tests" / "data" / "flow_reference"
"""The derived tables and arrays of FLOW's runs that ship (``derive.py`` there makes them from the raw runs)."""
SEEDS = (0, 1, 2)
PROFILE = "original_head"
"""The profile whose set-up FLOW's runs are: its clock, DRAC factor and petrol density score them."""


WINDOWS = {
    "warmup": (0, 2500),
    "2500-8000": (2500, 8000),
    "8000-11000": (8000, 11000),
    "11000-15000": (11000, 15000),
    "15000-17500": (15000, 17500),
}
"""FLOW's summary windows, steps [start, end)."""
WIDENING = "FLOW's min-max range widened on each side by {floor:g} + half its width"
"""The widened range's rule: three seeds of a chaotic ring span less than its spread, so the raw range alone is
too narrow a target; the floor (per quantity, :data:`FLOOR`) covers a range of width zero."""
FLOOR = {"ring_speed": 0.1, "rv_speed": 0.1, "rv_gap": 2.0, "stage_frac": 0.05, "hold_frac": 0.05}
"""The least widening of FLOW's seed range: m/s for speeds, m for gaps, a share of steps for the stages and hold."""
POLICIES = {
    "ours_authors_safety": "ours_safety_leader",
    "ours_authors_efficiency": "ours_efficiency_leader",
    "wu_authors": "wu_p05",
}
"""Our methods running the authors' 5 % policies, and FLOW's names of their runs."""


def flow_windows(folder: Path = FLOW_REFERENCE) -> dict:
    """FLOW's per-window summaries (``flow_windows.json``: by policy, seed, window, quantity)."""
    return json.loads((folder / "flow_windows.json").read_text())


def flow_seeds(policy: str, window: str) -> tuple[str, ...]:
    """FLOW's seeds that measure a window: in Wu's seed 0 the original's shock loop left three vehicles braking for
    good from step 9000 (the reference README's shock bug, which the suite does not reproduce), so its later
    windows say nothing about the ring."""
    if policy == "wu_p05" and WINDOWS[window][0] >= 8000:
        return ("1", "2")
    return tuple(str(s) for s in SEEDS)


def window_summary(
    speed: np.ndarray, gap: np.ndarray, held_steps: np.ndarray | None, stages: np.ndarray | None
) -> dict:
    """One rollout's numbers per window, as FLOW's runs summarise theirs: ``speed`` and ``gap`` (steps x vehicles,
    the RV last), the steps the free-flow hold decided and each step's classifier stage (None: the method has no
    classifier; its hold, if any, acts from warm-up's end)."""
    out = {}
    for name, (a, b) in WINDOWS.items():
        out[name] = {
            "ring_speed": float(speed[a:b].mean()),
            "rv_speed": float(speed[a:b, -1].mean()),
            "rv_gap": float(gap[a:b, -1].mean()),
        }
        if stages is not None and name != "warmup":
            out[name]["stage_frac"] = np.bincount(stages[a:b], minlength=6) / (b - a)
            held = np.zeros(0, int) if held_steps is None else np.asarray(held_steps)
            out[name]["hold_frac"] = float(np.count_nonzero((held >= a) & (held < b)) / (b - a))
    return out


def window_rows(ours: dict[int, dict], policy: str, flow: dict | None = None) -> list[dict]:
    """Every (window, quantity) of our seeds' summaries ``ours`` beside FLOW's runs of ``policy``: FLOW's seed range
    and mean, our mean and range, whether our mean lies inside FLOW's raw seed range (``inside_raw``) and inside it
    widened by :data:`WIDENING` (``widened_by``, ``inside_widened``; a stage share: one row per stage)."""
    flow = flow or flow_windows()
    rows = []
    for window in WINDOWS:
        seeds = flow_seeds(policy, window)
        for key, floor in FLOOR.items():
            if key not in ours[next(iter(ours))][window] or key not in flow["policies"][policy]["0"][window]:
                continue
            theirs = np.array([flow["policies"][policy][s][window][key] for s in seeds], dtype=float)
            mine = np.array([ours[s][window][key] for s in ours], dtype=float)
            for k, (t, o) in enumerate(zip(np.atleast_2d(theirs.T), np.atleast_2d(mine.T))):
                lo, hi = t.min(), t.max()
                slack = floor + 0.5 * (hi - lo)
                mean = o.mean()
                rows.append(
                    {
                        "window": window,
                        "quantity": key if theirs.ndim == 1 else f"{key}[{k}]",
                        "flow_mean": t.mean(),
                        "flow_min": lo,
                        "flow_max": hi,
                        "ours_mean": mean,
                        "ours_min": o.min(),
                        "ours_max": o.max(),
                        "inside_raw": bool(lo <= mean <= hi),
                        "widened_by": slack,
                        "inside_widened": bool(lo - slack <= mean <= hi + slack),
                        "widening": WIDENING.format(floor=floor),
                    }
                )
    return rows


def disagreements(ours: dict[int, dict], policy: str) -> list[str]:
    """Every (window, quantity) whose mean over our seeds lies outside FLOW's widened seed range."""
    return [
        f"{r['window']} {r['quantity']}: ours {r['ours_mean']:.3f}, FLOW {r['flow_min']:.3f}-{r['flow_max']:.3f}"
        for r in window_rows(ours, policy)
        if not r["inside_widened"]
    ]


def window_table(ours_by_method: dict[str, dict[int, dict]]) -> pd.DataFrame:
    """:func:`window_rows` of each of our methods (keys of :data:`POLICIES`), one table."""
    flow = flow_windows()
    rows = [
        {"method": method, "flow_run": POLICIES[method], **row}
        for method, ours in ours_by_method.items()
        for row in window_rows(ours, POLICIES[method], flow)
    ]
    return pd.DataFrame(rows)


def unwrapped(x: np.ndarray, length_m: float) -> np.ndarray:
    """Distance travelled from ring positions that wrap at ``length_m``."""
    step = np.diff(x, axis=0)
    return np.vstack([x[:1], x[:1] + np.cumsum(np.where(step < -length_m / 2, step + length_m, step), axis=0)])


def idm_metrics(seed: int, folder: Path = FLOW_REFERENCE, cfg: Config | None = None) -> dict[str, float]:
    """Table II's metrics of FLOW's IDM* run ``seed`` over the metric window (rows 8000-11600), with the values of
    ``cfg`` (default: :data:`PROFILE`'s)."""
    cfg = cfg or load_profile(PROFILE)
    dt, density, factor = cfg.ring.step_s, cfg.metrics.petrol_density_g_per_l, cfg.metrics.drac_gap_factor
    d = np.load(folder / "idm_classic_window.npz")
    length = json.loads((folder / "flow_windows.json").read_text())["ring_length_m"]
    gap, v, lead = (d[f"s{seed}_{k}"].astype(float)[:, None] for k in ("gap0", "speed0", "leader_speed0"))
    travelled = unwrapped(d[f"s{seed}_x"].astype(float), length)
    speeds = d[f"s{seed}_v"].astype(float)  # one row more: the step into the window's first row
    fuel = hbefa3_fuel_mg_per_s(speeds[1:], np.diff(speeds, axis=0) / dt)
    return {
        "ttc_s": float(m.time_to_collision(gap, v, lead).min()),
        "drac_mps2": float(m.drac(gap, v, lead, factor).max()),
        "fuel_economy_mpg": float(np.nanmean(m.fuel_economy_mpg(travelled, fuel, dt, density))),
        "throughput_vph": m.throughput_vph(travelled, length, dt),
    }


def flow_seeds_table(folder: Path = FLOW_REFERENCE) -> pd.DataFrame:
    """FLOW's IDM* runs as a profile's ``table2_seeds.csv`` holds them: one row per seed, the four metrics."""
    cfg = load_profile(PROFILE)
    return pd.DataFrame(
        [{"method": "idm", "penetration": 0.0, "seed": s, **idm_metrics(s, folder, cfg)} for s in SEEDS]
    )


def flow_table2(folder: Path = FLOW_REFERENCE) -> pd.DataFrame:
    """FLOW's Table II rows as a profile's exported Table II holds them (``<metric>_mean``, ``_std``, ``n_rollouts``):
    the IDM* row, over its three seeds."""
    runs = flow_seeds_table(folder)
    row: dict = {"method": "idm", "penetration": 0.0, "n_rollouts": len(runs)}
    for key in runs.columns[3:]:
        values = runs[key].to_numpy(dtype=float)
        row[f"{key}_mean"], row[f"{key}_std"] = float(np.mean(values)), float(np.std(values))
    return pd.DataFrame([row])
