"""Which reading of the paper moves which number: every paper-vs-code switch, one at a time (notebook 07 and
``python -m carl_lib attribute``; :mod:`carl_lib.reporting.attribution` ranks and draws the records).

Starting from one profile (say ``original``), each switch sets its keys to the other profile's values (the
paper's), the rows it can affect run again with the same seeds, and every Table II metric's mean is set beside the
unswitched one. Run both ways (from ``original`` towards ``paper`` and back) to see which choices carry a gap.
Records are ``{switch, method, penetration, metric, base, switched, shift}`` with ``shift`` relative to ``base``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from carl_lib.config import FREE_FLOW_HOLD_KEYS, SUMO_CAP_KEYS, Config
from carl_lib.controllers import classic_controllers
from carl_lib.evaluation.grid import Grid, grid_tasks, load_metrics, run_grids
from carl_lib.evaluation.methods import MethodSpec, available, get_method
from carl_lib.evaluation.rollout import RolloutConfigError, check_rollout
from carl_lib.reporting.tables import PAPER_METRICS, aggregate


@dataclass(frozen=True)
class Switch:
    """One paper-vs-code difference: the keys that switch together and the methods whose rows they can move."""

    keys: dict[str, tuple[str, ...]]
    methods: tuple[str, ...] | Callable[[MethodSpec], bool] | None = None
    """None: every method; names; or which registered methods, read when the switch is applied."""
    classic: bool = False
    """Also every classical RV controller (the registry's, when the switch is applied)."""

    def moves(self, method: str) -> bool:
        if self.classic and method in classic_controllers():
            return True
        if callable(self.methods):
            return method in available() and self.methods(get_method(method))
        return self.methods is None or method in self.methods


def rl(spec: MethodSpec) -> bool:
    return spec.family == "rl"


def carl(spec: MethodSpec) -> bool:
    return spec.family == "rl" and spec.leads_followers


def wu_type(spec: MethodSpec) -> bool:
    return spec.family == "rl" and spec.wu_type


def authors_carl(spec: MethodSpec) -> bool:
    return carl(spec) and spec.authors_of is not None


SWITCHES: dict[str, Switch] = {
    "RV acceleration bound": Switch({"rv": ("accel_bound_mps2",)}, rl, classic=True),
    "LACC gains and lag": Switch({"lacc": ("k1", "k2", "h_s", "command_delay_steps")}, ("lacc",)),
    "FollowerStopper third region": Switch({"follower_stopper": ("third_branch_uses_ego_speed",)}, ("fs",)),
    "perturbation count": Switch(
        {"perturbation": ("frequency_scope", "frequency_range", "frequency_period_s", "frequency_multiplier")}
    ),
    "perturbation intensity": Switch({"perturbation": ("intensity_min_abs_mps2", "rl_intensity_range_mps2")}),
    "duration mode trend": Switch({"perturbation": ("duration_mode_trend",)}),
    "perturbation window": Switch({"perturbation": ("end_step",)}),
    "bunched start": Switch({"ring": ("bunching_m", "bunching_scope")}, rl),
    "SUMO's IDM as the speed cap": Switch({"failsafe": SUMO_CAP_KEYS}),
    "SUMO's IDM driving RL RVs in warm-up": Switch({"rv": ("warmup_driver",)}, rl),
    "Wu's RVs dispersed": Switch({"rv": ("wu_placement",)}, wu_type),
    "free-flow hold": Switch({"rl": FREE_FLOW_HOLD_KEYS}, carl),
    "the authors' platoon leader, as coded": Switch({"authors": ("platoon_leader",)}, authors_carl),
    "DRAC factor": Switch({"metrics": ("drac_gap_factor",)}),
    "IDM* safety vehicles": Switch({"metrics": ("baseline_safety_scope",)}, ("idm",)),
}
"""The switches that change evaluation (reward and training choices act through the policies, which stay)."""


def switched(base: Config, other: Config, switch: Switch) -> Config:
    """``base`` with the switch's keys set to ``other``'s values."""
    theirs = other.to_dict()
    return base.replace(**{section: {k: theirs[section][k] for k in keys} for section, keys in switch.keys.items()})


def _means(tasks, out: Path) -> pd.DataFrame:
    return aggregate(load_metrics(tasks, out)).set_index(["method", "penetration"])


def attribute(
    base: Config,
    other: Config,
    methods,
    penetrations,
    seeds,
    out: Path,
    workers: int | None = None,
    switches: dict[str, Switch] = SWITCHES,
    base_out: Path | None = None,
) -> list[dict]:
    """Switch by switch, the metrics of the rows it can move, unswitched and switched (rollouts under ``out``;
    the unswitched ones under ``base_out`` if given, e.g. the Table II grid's folder, whose rollouts are reused).
    Every switch's grid runs in one pool."""
    out = Path(out)
    reference = Grid(base, grid_tasks(methods, penetrations, seeds), Path(base_out) if base_out else out / "base")
    grids = {}
    for name, switch in switches.items():
        cfg = switched(base, other, switch)
        if cfg == base:
            continue  # the two profiles agree here
        rows = [m for m in methods if switch.moves(m)]
        if not rows:
            continue
        folder = out / name.lower().replace(" ", "_").replace("*", "")
        try:
            check_rollout(cfg)
        except RolloutConfigError as err:  # e.g. the other profile's perturbation window outside a short run
            warnings.warn(f"switch {name!r} skipped: {err}", stacklevel=2)
            continue
        grids[name] = Grid(cfg, grid_tasks(rows, penetrations, seeds), folder)
    run_grids([reference, *grids.values()], workers=workers, progress=False)
    unswitched = _means(reference.tasks, reference.out)
    records = []
    for name, grid in grids.items():
        moved = _means(grid.tasks, grid.out)
        for key in moved.index:
            for metric in PAPER_METRICS:
                a, b = float(unswitched.loc[key, f"{metric}_mean"]), float(moved.loc[key, f"{metric}_mean"])
                records.append(
                    {
                        "switch": name,
                        "method": key[0],
                        "penetration": key[1],
                        "metric": metric,
                        "base": a,
                        "switched": b,
                        "shift": (b - a) / abs(a) if a else np.nan,
                    }
                )
    return records
