"""RV methods by name: what drives a rollout's RVs after warm-up.

A method is either a registered controller (every entry of :mod:`carl_lib.controllers`: IDM, FollowerStopper, PIwS,
BCM, LACC and any added there is a method of the same name) or a *driver factory*: ``factory(cfg, penetration, rng)``
returns a callable from the ring state to one acceleration per RV (trained policies; see :mod:`carl_lib.rl.methods`,
which registers the RL methods when :mod:`carl_lib.rl` is imported). The rollout engine and the grid look methods up
here and never import the RL package; the grid's worker processes import the modules that registered the methods
they run (:func:`registering_modules`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from carl_lib.config import Config
from carl_lib.controllers import CONTROLLERS
from carl_lib.registry import add, modules_of
from carl_lib.sim.ring import RingState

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

    def __post_init__(self) -> None:
        if (self.controller is None) == (self.driver is None):
            raise ValueError("a method needs exactly one of controller and driver")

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
        return MethodSpec(spec.description, controller=name, module=spec.module or spec.accel.__module__)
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
