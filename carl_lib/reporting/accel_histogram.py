"""Fig. 1 of the paper: accelerations of real car-following against IDM in the ring (the ring's from
:func:`carl_lib.stages.histogram.ring_idm_accelerations`)."""

from __future__ import annotations

import numpy as np

BINS = np.linspace(-4.0, 4.0, 120)
"""The original's bins; the axes show [-3, 3] (facts §7)."""
X_LIMITS = (-3.1, 3.1)


def share_within(accel: np.ndarray, bound: float = 0.5) -> float:
    """Share of accelerations with |a| <= bound."""
    accel = np.asarray(accel, dtype=float)
    accel = accel[np.isfinite(accel)]
    return float((np.abs(accel) <= bound).mean()) if accel.size else float("nan")
