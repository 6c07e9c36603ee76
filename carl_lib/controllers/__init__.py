"""Car-following controllers as pure vectorised functions, and the registry that names them.

Every controller has the signature ``f(nb, params, memory, dt) -> (accel, memory)``: ``nb`` is the
:class:`~carl_lib.controllers.neighbourhood.Neighbourhood` of the vehicles it drives, ``memory`` is whatever state
it carries from step to step (None for memoryless ones). To add an RV type, write one such function and add one entry to
:data:`CONTROLLERS` (or call :func:`register`); every controller is also a method of the same name for rollouts
(:mod:`carl_lib.evaluation.methods`). RL policies are methods with a driver instead (:mod:`carl_lib.rl.methods`).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial
from typing import Any

from carl_lib.config import Config, register_section
from carl_lib.controllers.bcm import bcm
from carl_lib.controllers.follower_stopper import follower_stopper
from carl_lib.controllers.idm import idm, idm_equilibrium_speed, idm_noise
from carl_lib.controllers.lacc import lacc, lacc_memory
from carl_lib.controllers.piws import piws, piws_memory
from carl_lib.registry import add


@dataclass(frozen=True)
class ControllerSpec:
    """A named RV controller: its function, where its parameters live, and its initial memory."""

    accel: Callable[..., tuple[Any, Any]]
    params: Callable[[Config], Any] = lambda cfg: None
    """Picks the controller's parameters out of a profile."""
    init_memory: Callable[[int, Any], Any] = lambda n, params: None
    """Memory for n controlled vehicles, made when the controller takes over after warm-up."""
    description: str = ""
    label: str = ""
    """Its name in Table II and the figures (default: the registered name)."""
    colour: str | None = None
    """Its colour in every figure that draws methods apart (None: the figure's own cycle)."""
    line_style: str | tuple = "-"
    """Its line style there: the second cue beside the colour."""
    family: str = "classic"
    """"classic": an RV controller, a row of Table II ranked against CARL in the claims and moved by the
    attribution's RV switches; "baseline": the 100 % HV ring (IDM*)."""
    parameters: type | None = None
    """Its own parameter section, for a controller outside the library: a dataclass with defaults, which a profile
    fills under ``plugins.<name>`` and ``params`` then returns (the library's controllers have sections of
    :class:`carl_lib.config.Config`)."""
    module: str = ""
    """The module that registered it, which the grid's workers import (set by :func:`register`)."""


CONTROLLERS: dict[str, ControllerSpec] = {
    "idm": ControllerSpec(
        idm, lambda cfg: cfg.idm, description="IDM, the 100 % HV baseline (IDM*)", label="IDM*", family="baseline"
    ),
    "fs": ControllerSpec(
        follower_stopper, lambda cfg: cfg.follower_stopper, description="FollowerStopper", label="FS", colour="#0072B2"
    ),
    "piws": ControllerSpec(
        piws, lambda cfg: cfg.piws, lambda n, p: piws_memory(n, p), "PI with saturation", label="PIwS", colour="#E69F00"
    ),
    "bcm": ControllerSpec(
        bcm, lambda cfg: cfg.bcm, description="bilateral control module", label="BCM", colour="#009E73"
    ),
    "lacc": ControllerSpec(
        lacc,
        lambda cfg: cfg.lacc,
        lambda n, p: lacc_memory(n),
        "linear adaptive cruise control",
        label="LACC",
        colour="#000000",
    ),
}
"""The registered controllers, in Table II's row order; the colours are Okabe and Ito's colour-blind-safe hues."""


class UnknownControllerError(KeyError):
    """A method name that is not in the registry."""

    def __str__(self) -> str:  # KeyError quotes its message; say it plainly
        return str(self.args[0])


def get_controller(name: str) -> ControllerSpec:
    """The registered controller ``name``, or an error listing the registered names."""
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise UnknownControllerError(
            f"unknown method {name!r}; registered: {sorted(CONTROLLERS)} (add one with carl_lib.controllers.register)"
        ) from None


def classic_controllers() -> tuple[str, ...]:
    """The RV controllers of Table II's classical rows, in registration order."""
    return tuple(name for name, spec in CONTROLLERS.items() if spec.family == "classic")


def register(name: str, spec: ControllerSpec, module: str | None = None) -> None:
    """Add an RV controller under ``name``, as registered by ``module`` (default: the caller's module, which the
    grid's workers import); it must not shadow one another module registered (the same module again, a
    re-import, replaces it). With ``spec.parameters``, profiles give it its parameters under ``plugins.<name>``."""
    if spec.parameters is not None:
        spec = replace(spec, params=partial(_plugin_parameters, name, spec.parameters))
    before = CONTROLLERS.get(name)
    add(CONTROLLERS, name, spec, module or sys._getframe(1).f_globals["__name__"], "a controller")  # refuses first
    if spec.parameters is not None:
        try:
            register_section(name, spec.parameters)
        except Exception:  # a section that cannot be a profile's: the controller is not registered either
            CONTROLLERS.pop(name)
            if before is not None:
                CONTROLLERS[name] = before
            raise


def _plugin_parameters(name: str, section: type, cfg: Config):
    """A plugin controller's parameters: the profile's ``plugins.<name>``, else its section's defaults."""
    return cfg.plugins.get(name) or section()


__all__ = [
    "CONTROLLERS",
    "ControllerSpec",
    "UnknownControllerError",
    "bcm",
    "classic_controllers",
    "follower_stopper",
    "get_controller",
    "idm",
    "idm_equilibrium_speed",
    "idm_noise",
    "lacc",
    "piws",
    "register",
]
