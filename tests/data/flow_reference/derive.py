"""Make this folder's derived table and arrays from FLOW's reference runs (read-only data, not code).

    python tests/data/flow_reference/derive.py <folder of the FLOW reference runs>

``flow_windows.json``: the per-window summaries of the authors' three 5 % policies in FLOW (3 seeds each), and per
IDM ring the onset of stop-and-go and the speed spread, straight from the runs' files. ``idm_classic_window.npz``:
the metric window (rows 8000-11600) of FLOW's three IDM* runs, only the arrays Table II's metrics read (vehicle 0's
gap, speed and leader speed; every vehicle's position, and its speed from row 7999 on).
``tests/test_flow_oracle.py`` checks both against the runs whenever they are on disk.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
POLICIES = ("ours_safety_leader", "ours_efficiency_leader", "wu_p05")
WINDOWS = ("warmup", "2500-8000", "8000-11000", "11000-15000", "15000-17500")
KEYS = ("ring_speed", "rv_speed", "rv_gap", "stage_frac", "hold_frac")
METRIC_ROWS = (8000, 11600)
RING_M = 260.4
"""FLOW's ring with its junction lanes (the runs' ring_length_incl_junctions)."""


def onset_step(v: np.ndarray, threshold: float = 1.0) -> int:
    """First row where the fastest and slowest vehicle differ by more than ``threshold`` m/s."""
    return int(np.flatnonzero(v.max(axis=1) - v.min(axis=1) > threshold)[0])


def derive(raw: Path) -> tuple[dict, dict[str, np.ndarray]]:
    table: dict = {"source": "flow_reference runs (README there): FLOW + SUMO 1.28 over TraCI", "policies": {}}
    for policy in POLICIES:
        runs = {}
        for seed in range(3):
            run = json.loads((raw / f"flow_{policy}_mean_s{seed}.json").read_text())
            runs[str(seed)] = {w: {k: run[w][k] for k in KEYS if k in run[w]} for w in WINDOWS}
        table["policies"][policy] = runs
    arrays, rings = {}, {}
    for name in ("flow_idm_classic_s0", "flow_idm_classic_s1", "flow_idm_classic_s2", "idm_noshock_s0"):
        d = np.load(raw / "per_vehicle" / f"{name}.npz")
        v = d["v"].astype(float)
        rings[name] = {
            "onset_step": onset_step(v),
            "speed_std": {str(s): float(v[s].std()) for s in (2000, 2500, 3000)},
        }
        if "classic" in name:
            lo, hi = METRIC_ROWS
            lead = np.take_along_axis(d["v"], np.maximum(d["leader"].astype(int), 0), axis=1)
            seed = name[-1]
            arrays[f"s{seed}_gap0"] = d["headway"][lo:hi, 0]
            arrays[f"s{seed}_speed0"] = d["v"][lo:hi, 0]
            arrays[f"s{seed}_leader_speed0"] = lead[lo:hi, 0]
            arrays[f"s{seed}_x"] = d["x"][lo:hi]
            arrays[f"s{seed}_v"] = d["v"][lo - 1 : hi]  # and the row before: each step's acceleration, for fuel
    table["idm_rings"] = rings
    table["ring_length_m"] = RING_M
    return table, arrays


if __name__ == "__main__":
    table, arrays = derive(Path(sys.argv[1]))
    (HERE / "flow_windows.json").write_text(json.dumps(table, indent=1, sort_keys=True) + "\n")
    np.savez_compressed(HERE / "idm_classic_window.npz", **arrays)
