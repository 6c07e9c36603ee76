"""CARL's hybrid perturbations of human vehicles: when, whom, how hard and how long.

Paper §"Perturbations via imitation learning and sampling": a count drawn uniformly from the frequency range per
HV per 6 minutes; each perturbation's intensity uniform in [-3, 3] m/s^2 (at headways above 5 m; closer, the
behavioural-cloning model gives the acceleration, step by step); its duration drawn from a triangular
distribution on [tau_min, tau_max] whose mode is mapped linearly from the intensity. The original code's variants
(one shared count, |a| >= 1, braking only, mode rising with intensity) are parameter values of the same sampler.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from carl_lib.config import PerturbationConfig

CloseHeadwayModel = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""Acceleration of a perturbed HV at close headway from (gap, own speed, leader speed) arrays."""


class PerturbationConfigError(ValueError):
    """A perturbation parameter outside its meaning."""


@dataclass(frozen=True)
class PerturbationSchedule:
    """Every perturbation of one rollout, and a dense step x vehicle table of active intensities."""

    vehicle: np.ndarray
    start_step: np.ndarray
    n_steps: np.ndarray
    intensity_mps2: np.ndarray
    mode_s: np.ndarray
    window_start: int
    step_s: float
    table: np.ndarray
    """Shape (window steps, vehicles): the sampled intensity while perturbed, NaN otherwise."""

    def at(self, step: int) -> np.ndarray | None:
        """Row of active intensities at ``step``, or None outside the window."""
        k = step - self.window_start
        if 0 <= k < self.table.shape[0]:
            return self.table[k]
        return None

    @property
    def duration_s(self) -> np.ndarray:
        return self.n_steps * self.step_s

    def __len__(self) -> int:
        return len(self.vehicle)


def check_config(cfg: PerturbationConfig) -> None:
    lo, hi = cfg.intensity_range_mps2
    if not lo < hi or max(abs(lo), abs(hi)) <= cfg.intensity_min_abs_mps2:
        raise PerturbationConfigError(
            f"intensity_range_mps2 {cfg.intensity_range_mps2} leaves nothing above |a| >= {cfg.intensity_min_abs_mps2}"
        )
    if not 0 < cfg.tau_min_s < cfg.tau_max_s:
        raise PerturbationConfigError(f"need 0 < tau_min_s < tau_max_s, got {cfg.tau_min_s}, {cfg.tau_max_s}")
    if cfg.frequency_multiplier < 1:
        raise PerturbationConfigError(f"frequency_multiplier must be at least 1, got {cfg.frequency_multiplier}")
    if not 0 <= cfg.frequency_range[0] <= cfg.frequency_range[1]:
        raise PerturbationConfigError(
            f"frequency_range must be [low, high] with 0 <= low <= high, got {cfg.frequency_range}"
        )
    if cfg.end_step <= cfg.start_step:
        raise PerturbationConfigError(f"end_step {cfg.end_step} must exceed start_step {cfg.start_step}")


def sample_intensity(rng: np.random.Generator, n: int, cfg: PerturbationConfig) -> np.ndarray:
    """Uniform on ``intensity_range_mps2``, redrawing magnitudes below ``intensity_min_abs_mps2``."""
    lo, hi = cfg.intensity_range_mps2
    out = rng.uniform(lo, hi, size=n)
    weak = np.abs(out) < cfg.intensity_min_abs_mps2
    while weak.any():
        out[weak] = rng.uniform(lo, hi, size=int(weak.sum()))
        weak = np.abs(out) < cfg.intensity_min_abs_mps2
    return out


def duration_mode(intensity: np.ndarray, cfg: PerturbationConfig) -> np.ndarray:
    """Modal duration mapped linearly from |intensity| onto [tau_min, tau_max].

    "negative" (the paper): the weakest intensity maps to tau_max, the strongest to tau_min.
    """
    lo, hi = cfg.intensity_range_mps2
    a_min, a_max = cfg.intensity_min_abs_mps2, max(abs(lo), abs(hi))
    frac = np.clip((np.abs(intensity) - a_min) / (a_max - a_min), 0.0, 1.0)
    if cfg.duration_mode_trend == "negative":
        frac = 1.0 - frac
    return cfg.tau_min_s + frac * (cfg.tau_max_s - cfg.tau_min_s)


def triangular_pdf(tau: np.ndarray, mode: float, tau_min: float, tau_max: float) -> np.ndarray:
    """The paper's piecewise triangular density of the duration given its mode."""
    tau = np.asarray(tau, dtype=float)
    span = tau_max - tau_min
    rising = 2.0 * (tau - tau_min) / (span * max(mode - tau_min, 1e-12))
    falling = 2.0 * (tau_max - tau) / (span * max(tau_max - mode, 1e-12))
    pdf = np.where(tau < mode, rising, falling)
    return np.where((tau >= tau_min) & (tau <= tau_max), pdf, 0.0)


def sample_duration(rng: np.random.Generator, mode: np.ndarray, cfg: PerturbationConfig) -> np.ndarray:
    """Durations from the triangular distribution on [tau_min, tau_max] with the given modes."""
    return rng.triangular(cfg.tau_min_s, mode, cfg.tau_max_s)


def _counts(rng: np.random.Generator, n_hv: int, cfg: PerturbationConfig, window_s: float) -> np.ndarray:
    lo, hi = cfg.frequency_range
    scale = window_s / cfg.frequency_period_s
    k = cfg.frequency_multiplier
    if cfg.frequency_scope == "per_hv":
        return np.rint(rng.integers(lo, hi + 1, size=n_hv) * k * scale).astype(int)
    return np.rint(np.array([rng.integers(lo, hi + 1)]) * k * scale).astype(int)


def for_family(cfg: PerturbationConfig, family: str) -> PerturbationConfig:
    """The perturbations of a method ``family`` ("classic" or "rl"): RL runs take ``rl_intensity_range_mps2``
    when it is set (the original perturbed them by braking only)."""
    if family == "rl" and cfg.rl_intensity_range_mps2:
        return dataclasses.replace(cfg, intensity_range_mps2=tuple(cfg.rl_intensity_range_mps2))
    return cfg


def sample_schedule(
    cfg: PerturbationConfig, hv_index: np.ndarray, n_vehicles: int, step_s: float, rng: np.random.Generator
) -> PerturbationSchedule:
    """Draw one rollout's perturbations over [start_step, end_step).

    per_hv: each HV gets its own count, at uniformly random start steps; a perturbation that would overlap the
    same HV's previous one starts when that one ends (and is dropped if it no longer fits the window).
    shared_total: one count for the fleet, evenly spaced starts, each on an HV drawn at random (the original).
    """
    check_config(cfg)
    hv_index = np.asarray(hv_index, dtype=int)
    n_window = cfg.end_step - cfg.start_step
    window_s = n_window * step_s
    table = np.full((n_window, n_vehicles), np.nan)
    counts = _counts(rng, len(hv_index), cfg, window_s) if len(hv_index) else np.zeros(0, dtype=int)
    total = int(counts.sum())
    intensity = sample_intensity(rng, total, cfg)
    mode = duration_mode(intensity, cfg)
    n_steps = (
        np.maximum(1, np.rint(sample_duration(rng, mode, cfg) / step_s).astype(int)) if total else np.zeros(0, int)
    )
    if cfg.frequency_scope == "per_hv":
        vehicle = np.repeat(hv_index, counts)
        offset = rng.integers(0, n_window, size=total) if total else np.zeros(0, dtype=int)
    else:
        vehicle = hv_index[rng.integers(0, len(hv_index), size=total)] if total else np.zeros(0, dtype=int)
        offset = np.linspace(0, n_window, total, endpoint=False).astype(int)

    keep = np.zeros(total, dtype=bool)
    free_from = {}
    for k in np.lexsort((offset, vehicle)) if cfg.frequency_scope == "per_hv" else range(total):
        v = int(vehicle[k])
        begin = max(int(offset[k]), free_from.get(v, 0))
        end = begin + int(n_steps[k])
        if end > n_window:
            continue
        offset[k] = begin
        free_from[v] = end
        table[begin:end, v] = intensity[k]
        keep[k] = True
    order = np.argsort(offset[keep], kind="stable")
    return PerturbationSchedule(
        vehicle=vehicle[keep][order],
        start_step=cfg.start_step + offset[keep][order],
        n_steps=n_steps[keep][order],
        intensity_mps2=intensity[keep][order],
        mode_s=mode[keep][order],
        window_start=cfg.start_step,
        step_s=step_s,
        table=table,
    )
