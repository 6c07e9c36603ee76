"""CARL's hybrid perturbations: which of a measured perturbation model's ranges a ring run takes.

Ring runs take the measured duration and frequency ranges as ``perturbation.data_ranges`` says: by default only
when they come from real I-24 MOTION data, since ranges measured on the synthetic stand-in describe its generator,
not human drivers. :mod:`carl_lib.stages.perturbations` applies them (and the behavioural-cloning model) to a
profile from the notebooks' products.
"""

from __future__ import annotations

from carl_lib.config import PerturbationConfig, choices

DATA_RANGES = choices(PerturbationConfig, "data_ranges")


def ranges_apply(rule: str, model: dict) -> bool:
    """Whether ``perturbation.data_ranges`` = ``rule`` takes the ranges of ``model``."""
    return rule == "always" or (rule == "real_only" and model.get("synthetic") is False)


def data_ranges(model: dict) -> dict:
    """The ``perturbation`` keys a perturbation model's measured ranges set (those it measured)."""
    used = {}
    lo, hi = model.get("tau_min_s"), model.get("tau_max_s")
    if lo is not None and hi is not None and lo < hi:
        used.update(tau_min_s=lo, tau_max_s=hi)
    lo, hi = model.get("frequency_min_per_6min"), model.get("frequency_max_per_6min")
    if lo is not None and hi is not None:  # null when no vehicle was followed long enough
        used["frequency_range"] = [int(round(lo)), max(int(round(lo)), int(round(hi)))]
    return used
