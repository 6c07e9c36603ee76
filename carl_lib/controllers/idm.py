"""Intelligent Driver Model (Treiber and Kesting 2013) with FLOW's acceleration noise."""

from __future__ import annotations

import numpy as np

from carl_lib.config import IDMParams
from carl_lib.controllers.neighbourhood import Neighbourhood

MIN_GAP_M = 1e-3
"""Gaps below this are raised to it (as FLOW does) so that the interaction term stays finite."""


def idm(nb: Neighbourhood, p: IDMParams, memory: None = None, dt: float = 0.1) -> tuple[np.ndarray, None]:
    """IDM acceleration a [1 - (v / v0)^delta - (s* / s)^2], s* = s0 + max(0, v T + v dv / (2 sqrt(a b))).

    Noise-free; :func:`idm_noise` adds the stochastic part.
    """
    v = nb.speed
    s = np.maximum(nb.gap, MIN_GAP_M)
    s_star = p.s0 + np.maximum(0.0, v * p.T + v * (v - nb.leader_speed) / (2.0 * np.sqrt(p.a * p.b)))
    return p.a * (1.0 - (v / p.v0) ** p.delta - (s_star / s) ** 2), memory


def idm_noise(rng: np.random.Generator, n: int | tuple[int, int], p: IDMParams, dt: float) -> np.ndarray:
    """FLOW's noise: sqrt(dt) * N(0, sigma) per vehicle and step (std 0.0632 m/s^2 at sigma 0.2, dt 0.1); ``n``
    vehicles, or (steps, vehicles)."""
    return np.sqrt(dt) * rng.normal(0.0, p.noise_sigma, size=n)


def idm_equilibrium_speed(gap_m: float, p: IDMParams) -> float:
    """Speed at which uniform IDM flow with bumper gap ``gap_m`` has zero acceleration (bisection)."""
    lo, hi = 0.0, p.v0
    for _ in range(200):
        v = 0.5 * (lo + hi)
        s_star = p.s0 + v * p.T
        if 1.0 - (v / p.v0) ** p.delta - (s_star / gap_m) ** 2 > 0:
            lo = v
        else:
            hi = v
    return 0.5 * (lo + hi)
