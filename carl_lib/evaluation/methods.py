"""RV methods by name: what drives a rollout's RVs after warm-up.

A method is either a registered controller (every entry of :mod:`carl_lib.controllers`: IDM, FollowerStopper, PIwS,
BCM, LACC and any added there is a method of the same name) or a *driver factory*: ``factory(cfg, penetration, rng)``
returns a callable from the ring state to one acceleration per RV (trained policies; see :mod:`carl_lib.rl.methods`,
which registers the RL methods when :mod:`carl_lib.rl` is imported). The rollout engine and the grid look methods up
here and never import the RL package; the grid's worker processes import the modules that registered the methods
they run (:func:`registering_modules`).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from carl_lib.config import Config
from carl_lib.controllers import CONTROLLERS
from carl_lib.registry import add, modules_of
from carl_lib.sim.ring import RingState

ROLES = ("safety", "efficiency")
"""The roles in a merged row, in its members' order: the Safety columns' RV, then the rest's."""

RVDriver = Callable[[RingState], np.ndarray]
"""Ring state -> one acceleration per RV (in fleet order), called every step after warm-up."""


@dataclass(frozen=True)
class MethodSpec:
    """One RV method: a controller, or a factory of a per-step driver."""

    description: str
    controller: str | None = None
    """Name of the registered controller that drives the RVs; None when ``driver`` does."""
    driver: Callable[[Config, float, np.random.Generator], RVDriver] | None = None
    """``driver(cfg, penetration, rng)`` -> the per-step driver of one rollout (e.g. trained policies); ``rng`` is
    the rollout's own generator for anything it draws (sampled actions)."""
    input_files: Callable[[Config, float], dict[str, Path]] | None = None
    """Files the method reads, by role: their digests make rollouts made with older files stale."""
    family: str = "classic"
    """"classic" (a controller) or "rl" (policies): the original perturbed the two differently."""
    leads_followers: bool = False
    """Above one RV, the platoon's front RV is a frozen leader ahead of followers (CARL), not one of the agents."""
    wu_type: bool = False
    """The RVs are Wu et al.'s (their own vType in the original: SUMO's default minGap)."""
    module: str = ""
    """Module that registered the method; the grid's worker processes import it."""
    label: str = ""
    """Its name in Table II and the figures (default: the registered name)."""
    setting: str | None = None
    """The RL setting whose trained policies drive it (:mod:`carl_lib.rl.settings`), None for a controller."""
    merged_row: str | None = None
    """The merged row it is part of (:func:`register_merged_row`), as the paper's "Ours" merges two RVs ..."""
    merged_role: Literal["safety", "efficiency"] | None = None
    """... in the role it plays there: "safety" gives the row its Safety columns, "efficiency" the rest."""
    authors_of: str | None = None
    """The method of this suite's it is the authors' own policies of: their row is set beside its paper numbers
    and figures draw the two alike."""
    colour: str | None = None
    """Its colour in every figure that draws methods apart (None: the figure's own cycle) ..."""
    line_style: str | tuple = "-"
    """... and its line style, the second cue beside the colour."""

    def __post_init__(self) -> None:
        if (self.controller is None) == (self.driver is None):
            raise ValueError("a method needs exactly one of controller and driver")
        if (self.merged_row is None) != (self.merged_role is None):
            raise ValueError("a method in a merged row needs its role there (merged_role), and only then")
        if self.merged_role not in (None, *ROLES):
            raise ValueError(f"merged_role must be one of {ROLES}, not {self.merged_role!r}")

    def files(self, cfg: Config, penetration: float) -> dict[str, Path]:
        return self.input_files(cfg, penetration) if self.input_files else {}


class UnknownMethodError(KeyError):
    """A method name that is not registered."""

    def __str__(self) -> str:  # KeyError quotes its message; say it plainly
        return str(self.args[0])


METHODS: dict[str, MethodSpec] = {}
"""Methods driven by a factory (the controllers are methods without an entry here)."""


def register(name: str, spec: MethodSpec, module: str | None = None) -> MethodSpec:
    """Add a method under ``name`` by the registries' one rule (:func:`carl_lib.registry.add`); ``module`` (default:
    the driver's) is imported by the grid's workers. A controller's name is refused: it is a method already."""
    if name in CONTROLLERS:
        raise ValueError(f"a method named {name!r} is registered already (the controller {name!r})")
    owner = module or (spec.driver.__module__ if spec.driver else __name__)
    return add(METHODS, name, spec, owner, "a method")


def get_method(name: str) -> MethodSpec:
    """The registered method ``name``, or an error listing the registered names."""
    if name in METHODS:
        return METHODS[name]
    if name in CONTROLLERS:
        spec = CONTROLLERS[name]
        module = spec.module or spec.accel.__module__
        return MethodSpec(
            spec.description,
            controller=name,
            module=module,
            label=spec.label,
            colour=spec.colour,
            line_style=spec.line_style,
        )
    hint = "" if any(s.family == "rl" for s in METHODS.values()) else " (RL methods: import carl_lib.rl)"
    raise UnknownMethodError(
        f"unknown method {name!r}; registered: {available()}{hint} "
        "(add a controller with carl_lib.controllers.register, a policy method with "
        "carl_lib.evaluation.methods.register)"
    )


def available() -> list[str]:
    """Every method name: the controllers and the registered drivers."""
    return sorted(set(METHODS) | set(CONTROLLERS))


def registering_modules(names) -> list[str]:
    """The modules that registered ``names``, for worker processes to import before they run them."""
    return modules_of((get_method(n) for n in names), __name__, "carl_lib.controllers")


@dataclass(frozen=True)
class MergedRow:
    """A row of Table II that merges two methods as the paper's "Ours" row does: the Safety columns of the member
    in the "safety" role, the rest of the one in the "efficiency" role (its members name it: ``merged_row``)."""

    label: str
    authors_of: str | None = None
    """The merged row of this suite's it is the authors' policies of (their row beside its paper numbers)."""
    module: str = ""


MERGED_ROWS: dict[str, MergedRow] = {}


def register_merged_row(name: str, row: MergedRow, module: str | None = None) -> MergedRow:
    """Add a merged row under ``name`` (its members are the methods registered with ``merged_row=name``)."""
    if name in CONTROLLERS or name in METHODS:
        raise ValueError(f"a merged row named {name!r} would hide the method of that name")
    return add(MERGED_ROWS, name, row, module or sys._getframe(1).f_globals["__name__"], "a merged row")


def driven_methods(family: str = "rl") -> list[str]:
    """The registered methods driven by a factory of ``family``, in registration order."""
    return [name for name, spec in METHODS.items() if spec.family == family]


def own_methods() -> list[str]:
    """The RL methods of this suite's own policies (not the authors'), in registration order."""
    return [name for name in driven_methods() if METHODS[name].authors_of is None]


def merged_rows() -> dict[str, tuple[str, str]]:
    """Each merged row with its members (safety role, efficiency role), for the rows whose two members are both
    registered; in registration order."""
    out = {}
    for row in MERGED_ROWS:
        members = {spec.merged_role: name for name, spec in METHODS.items() if spec.merged_row == row}
        if all(role in members for role in ROLES):
            out[row] = tuple(members[role] for role in ROLES)
    return out


def member(row: str, role: str) -> str:
    """The method in ``role`` ("safety" or "efficiency") of the merged row ``row``."""
    return merged_rows()[row][ROLES.index(role)]


def row_label(name: str) -> str:
    """The name of a Table II row (a method or a merged row) in the tables and figures."""
    if name in MERGED_ROWS:
        return MERGED_ROWS[name].label
    return get_method(name).label or name


def row_order() -> list[str]:
    """Table II's rows in order: the controllers, then the driven methods, each merged row just before its
    members (safety role first)."""
    rows = list(CONTROLLERS)
    merged = merged_rows()
    for name, spec in METHODS.items():
        if spec.merged_row in merged:
            if spec.merged_row not in rows:
                rows += [spec.merged_row, *merged[spec.merged_row]]
        elif name not in rows:
            rows.append(name)
    return rows


def authors_of(name: str) -> str | None:
    """The row of this suite's whose policies the row ``name`` (a method or a merged row) is the authors' of."""
    if name in MERGED_ROWS:
        return MERGED_ROWS[name].authors_of
    spec = METHODS.get(name)
    return spec.authors_of if spec else None


def authors_row(name: str) -> str | None:
    """The row of the authors' policies of this suite's row ``name``, if one is registered."""
    for row in (*METHODS, *MERGED_ROWS):
        if authors_of(row) == name:
            return row
    return None


def paper_row(name: str) -> str:
    """The row of the paper's table a row is compared with: its own, or for the authors' policies ours."""
    return authors_of(name) or name


def policy_sources() -> dict[str, tuple[str, str]]:
    """Whose policies a paper claim is judged on: "ours" (this suite's) and "authors" (the authors' own, when
    registered), each with its merged CARL row and the Wu method ranked beside it."""
    out = {}
    for row in merged_rows():
        source = "ours" if authors_of(row) is None else "authors"
        wu = [
            m for m in driven_methods() if METHODS[m].wu_type and (METHODS[m].authors_of is None) == (source == "ours")
        ]
        if wu:
            out.setdefault(source, (row, wu[0]))  # the first registered: the paper's "Ours" (a later one its own)
    return out


class LiveMapping(Mapping):
    """A mapping made anew from the registries at each read: a method registered later is in it."""

    def __init__(self, make: Callable[[], dict]) -> None:
        self._make = make

    def __getitem__(self, key):
        return self._make()[key]

    def __iter__(self) -> Iterator:
        return iter(self._make())

    def __len__(self) -> int:
        return len(self._make())
