"""The metrics a rollout reports, each a :class:`Metric` that carries its own facts: how it is computed from the
metric window, its label and unit, which way is better, its column group in Table II, how it prints, its version.

:func:`register_metric` adds one; the rollout records every registered metric in ``metrics.json``, a rollout made
before a metric existed (or at another version of it) is redone, and Table II, the parity tables and the sweep
take their columns from here. The paper's four and the window's mean speed are registered below.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass

import numpy as np

from carl_lib.config import Config
from carl_lib.evaluation import metrics as m
from carl_lib.registry import add, modules_of


@dataclass(frozen=True)
class MetricWindow:
    """What a metric reads of one rollout: arrays (steps, vehicles) over the metric window, and the columns of
    the vehicles its safety metrics judge (the RVs; the 100 % HV baseline's, :func:`safety_vehicles`)."""

    cfg: Config
    gap: np.ndarray
    """Bumper-to-bumper gap to the leader (m)."""
    speed: np.ndarray
    leader_speed: np.ndarray
    travelled: np.ndarray
    """Distance travelled since the start (m)."""
    fuel_mg_per_s: np.ndarray
    safety: np.ndarray
    """Columns of the safety vehicles."""

    def of_safety(self, values: np.ndarray) -> np.ndarray:
        return values[:, self.safety]


@dataclass(frozen=True)
class Metric:
    """One metric of a rollout."""

    name: str
    """Its key in ``metrics.json`` and the stem of its Table II columns (``<name>_mean``, ...)."""
    compute: Callable[[MetricWindow], float]
    label: str
    unit: str
    higher_is_better: bool
    group: str = ""
    """Table II's column group ("Safety", "Efficiency"); empty: recorded, not a column of Table II."""
    decimals: int = 2
    """Decimals of its mean in Table II's Markdown and LaTeX."""
    latex_unit: str = ""
    """The unit as LaTeX, where it differs from ``unit``."""
    version: int = 1
    """Raise it when ``compute`` changes: rollouts recorded at another version are redone."""
    twin_tolerance: float = 0.0
    """Relative difference allowed between a twin rollout's value and SUMO's in the grid's standing check
    (:func:`carl_lib.evaluation.grid.compare_with_sumo`): 0, equal, for what positions and speeds alone decide (the twin
    equals SUMO there bit for bit, and its fuel model is SUMO's to the coasting cut-off); :data:`ROUND_OFF_TOLERANCE`
for what sums many values."""
    module: str = ""
    """The module that registered it, which the grid's worker processes import (set by :func:`register_metric`)."""

    @property
    def in_table(self) -> bool:
        return bool(self.group)


METRICS: dict[str, Metric] = {}
"""The registered metrics by name, in registration order (Table II's column order)."""


RESERVED = (
    "window",
    "safety_vehicles",
    "collisions",
    "n_rv",
    "n_perturbations",
    "bc_model_used",
    "bc_model_calls",
    "speed_series",
    "method",
    "penetration",
    "seed",
    "parameters",
    "inputs",
    "identity",
    "provenance",
)
"""The other keys of ``metrics.json``: no metric may take one."""


def register_metric(metric: Metric, module: str | None = None) -> Metric:
    """Make ``metric`` one that every rollout records (and, with a ``group``, a column of Table II), as
    registered by ``module`` (default: the caller's module, which the grid's workers import); refuses a name
    another module registered or ``metrics.json`` uses for something else. The same module registering it again
    (a re-import) replaces it."""
    if metric.name in RESERVED:
        raise ValueError(f"a metric may not be named {metric.name!r}: metrics.json holds it already")
    return add(METRICS, metric.name, metric, module, "a metric")


def get_metric(name: str) -> Metric:
    try:
        return METRICS[name]
    except KeyError:
        raise KeyError(f"unknown metric {name!r}; metrics: {list(METRICS)}") from None


def table_metrics() -> list[Metric]:
    """Table II's metrics in column order: by group (in the order the groups first appear), then by registration
    (the paper's four: TTC, DRAC | FE, throughput)."""
    tabled = [metric for metric in METRICS.values() if metric.in_table]
    groups = list(dict.fromkeys(metric.group for metric in tabled))
    return sorted(tabled, key=lambda metric: groups.index(metric.group))


def compute_all(window: MetricWindow) -> dict[str, float]:
    """Every registered metric of one rollout's window."""
    return {name: float(metric.compute(window)) for name, metric in METRICS.items()}


def versions() -> dict[str, int]:
    """Each metric's version: part of a rollout's identity, so that a new or changed metric redoes old rollouts."""
    return {name: metric.version for name, metric in METRICS.items()}


def modules() -> list[str]:
    """The modules outside this one that registered metrics (worker processes import them)."""
    return modules_of(METRICS.values(), __name__)


class MetricField(Mapping):
    """One field of every registered metric by name (``LABELS["ttc_s"] == "TTC"``), live: a metric registered
    later is in it too."""

    def __init__(self, field: str) -> None:
        self.field = field

    def __getitem__(self, name: str):
        if name not in METRICS:
            raise KeyError(name)
        return getattr(METRICS[name], self.field)

    def __iter__(self) -> Iterator[str]:
        return iter(METRICS)

    def __len__(self) -> int:
        return len(METRICS)


def _mpg(w: MetricWindow) -> np.ndarray:
    return m.fuel_economy_mpg(w.travelled, w.fuel_mg_per_s, w.cfg.ring.step_s, w.cfg.metrics.petrol_density_g_per_l)


def _ttc(w: MetricWindow) -> float:
    return m.time_to_collision(w.of_safety(w.gap), w.of_safety(w.speed), w.of_safety(w.leader_speed)).min()


def _drac(w: MetricWindow) -> float:
    gap, speed, lead = w.of_safety(w.gap), w.of_safety(w.speed), w.of_safety(w.leader_speed)
    return m.drac(gap, speed, lead, w.cfg.metrics.drac_gap_factor).max()


# the paper's four (worst-case TTC and DRAC of the safety vehicles; fuel economy and throughput of all vehicles),
# then what the rollout also records
register_metric(Metric("ttc_s", _ttc, "TTC", "s", True, "Safety"))
register_metric(Metric("drac_mps2", _drac, "DRAC", "m/s²", False, "Safety", latex_unit="m/s$^2$"))
ROUND_OFF_TOLERANCE = 1e-12
"""For what the twin and SUMO compute from equal values in another order: NumPy sums an array in an order that
follows its layout, which differs between the twin's rings side by side and SUMO's one ring (measured: the last
bit or two, up to 4e-16)."""
register_metric(
    Metric(
        "fuel_economy_mpg",
        lambda w: np.nanmean(_mpg(w)),
        "FE",
        "mpg",
        True,
        "Efficiency",
        twin_tolerance=ROUND_OFF_TOLERANCE,
    )
)
register_metric(
    Metric(
        "fuel_economy_vehicle_std_mpg",
        lambda w: np.nanstd(_mpg(w)),
        "FE spread across vehicles",
        "mpg",
        False,
        twin_tolerance=ROUND_OFF_TOLERANCE,
    )
)
register_metric(
    Metric(
        "throughput_vph",
        lambda w: m.throughput_vph(w.travelled, w.cfg.ring.length_m, w.cfg.ring.step_s),
        "Throughput",
        "veh/h",
        True,
        "Efficiency",
        decimals=0,
    )
)
register_metric(
    Metric(
        "mean_speed_mps",
        lambda w: m.mean_speed(w.speed),
        "mean speed",
        "m/s",
        True,
        twin_tolerance=ROUND_OFF_TOLERANCE,
    )
)
