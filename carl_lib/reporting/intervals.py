"""95 % intervals over seeds: the percentile bootstrap every verdict and Table II cell carries.

One procedure, so that anyone can recompute an interval from the per-seed table: each interval draws from a fresh
PCG64 generator seeded :data:`SEED`; for each sample in the order given it draws the indices
``rng.integers(0, n, size=(RESAMPLES, n))`` and takes the resampled means (``values[idx].mean(axis=1)``); the
statistic of those means is computed replicate by replicate, and the interval is its 2.5th and 97.5th percentiles
(NumPy's linear rule). Only finite values count. A constant sample gives a zero-width interval, never NaN.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

RESAMPLES = 10_000
"""Bootstrap replicates per interval."""
SEED = 0
"""The seed of every interval's generator."""
LEVEL = 0.95
"""The intervals' coverage."""


def finite(values: Sequence[float]) -> np.ndarray:
    """The finite values of a sample, as floats."""
    x = np.asarray([v for v in values if v is not None], dtype=float)
    return x[np.isfinite(x)]


def resampled_means(samples: Sequence[Sequence[float]], seed: int = SEED, resamples: int = RESAMPLES) -> list:
    """The bootstrap means of each sample (arrays of ``resamples``), drawn in order from one generator; an empty
    sample gives NaN means."""
    rng = np.random.default_rng(seed)
    out = []
    for values in samples:
        x = finite(values)
        if x.size == 0:
            out.append(np.full(resamples, np.nan))
            continue
        idx = rng.integers(0, x.size, size=(resamples, x.size))
        out.append(x[idx].mean(axis=1))
    return out


def percentile_interval(replicates: np.ndarray) -> tuple[float, float]:
    """The central :data:`LEVEL` interval of bootstrap replicates; NaN when any replicate is NaN."""
    replicates = np.asarray(replicates, dtype=float)
    if replicates.size == 0 or np.isnan(replicates).any():
        return float("nan"), float("nan")
    tail = (1 - LEVEL) / 2 * 100
    low, high = np.percentile(replicates, [tail, 100 - tail])
    return float(low), float(high)


def mean_interval(values: Sequence[float]) -> tuple[float, float]:
    """The 95 % interval of a sample's mean."""
    x = finite(values)
    if x.size and (x == x[0]).all():
        return float(x[0]), float(x[0])  # constant: resampling cannot move it (and rounding must not)
    return percentile_interval(resampled_means([x])[0])


def statistic_interval(samples: Sequence[Sequence[float]], statistic: Callable[..., np.ndarray]) -> tuple[float, float]:
    """The 95 % interval of ``statistic(*means)``, a function of the samples' means (vectorised over
    replicates), each sample resampled on its own (the seeds of two methods are independent rollouts)."""
    return percentile_interval(statistic(*resampled_means(samples)))


def seeds_to_decide(n_seeds: int, measured: float, low: float, high: float, boundary: float) -> float:
    """Seeds per cell that would shrink an interval straddling ``boundary`` to one side of it, at today's spread
    (the half-width falls as 1/sqrt(seeds)); inf when the measured value lies on the boundary."""
    distance = abs(measured - boundary)
    half = (high - low) / 2
    if not (np.isfinite(distance) and np.isfinite(half)) or n_seeds <= 0:
        return float("nan")
    if distance == 0:
        return float("inf")
    return float(max(n_seeds + 1, math.ceil(n_seeds * (half / distance) ** 2)))
