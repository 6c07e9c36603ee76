"""Savitzky-Golay derivatives computed without a BLAS or LAPACK kernel, so that they give the same bits on
every CPU.

``scipy.signal.savgol_coeffs`` solves a least-squares problem with LAPACK and ``np.convolve`` sums with a BLAS
dot; both round differently under different OpenBLAS kernels. Here the taps are exact rationals rounded once to
float64, and the correlation is a fixed sequence of elementwise products and sums, one tap at a time, which IEEE
arithmetic rounds the same everywhere.
"""

from __future__ import annotations

from fractions import Fraction
from math import factorial

import numpy as np


def savgol_taps(window: int, order: int, deriv: int, delta: float) -> np.ndarray:
    """Taps ``c[0..window-1]`` such that ``sum_k c[k] * y[i + k]`` is the ``deriv``-th derivative at the centre
    ``i + window // 2`` of the degree-``order`` least-squares polynomial through the window (samples ``delta``
    apart); each tap is the exact value rounded once."""
    if window % 2 != 1 or window <= order:
        raise ValueError(f"Savitzky-Golay window must be odd and longer than the order: {window}, order {order}")
    if not 0 <= deriv <= order:
        raise ValueError(f"derivative {deriv} outside 0..{order}")
    half = window // 2
    offsets = range(-half, half + 1)
    # normal equations (A^T A) a = A^T y with A[j, k] = j^k, solved exactly for the row of deriv's coefficient
    gram = [[Fraction(sum(j ** (r + c) for j in offsets)) for c in range(order + 1)] for r in range(order + 1)]
    inverse_row = _solve(gram, [Fraction(int(r == deriv)) for r in range(order + 1)])  # gram is symmetric
    scale = factorial(deriv) / Fraction(delta) ** deriv
    return np.array([float(scale * sum(w * j**k for k, w in enumerate(inverse_row))) for j in offsets])


def _solve(matrix: list[list[Fraction]], rhs: list[Fraction]) -> list[Fraction]:
    """Gauss-Jordan elimination in exact arithmetic (the matrices here are at most a few rows)."""
    n = len(rhs)
    rows = [row[:] + [b] for row, b in zip(matrix, rhs)]
    for col in range(n):
        pivot = next(r for r in range(col, n) if rows[r][col] != 0)
        rows[col], rows[pivot] = rows[pivot], rows[col]
        for r in range(n):
            if r != col and rows[r][col] != 0:
                factor = rows[r][col] / rows[col][col]
                rows[r] = [a - factor * b for a, b in zip(rows[r], rows[col])]
    return [rows[r][n] / rows[r][r] for r in range(n)]


def correlate_valid(x: np.ndarray, taps: np.ndarray) -> np.ndarray:
    """``out[j, i] = sum_k taps[j, k] * x[i + k]`` for every full window, summed tap by tap from ``k = 0``.

    ``taps`` is one row per output (e.g. both derivatives at once); the result has ``len(x) - window + 1``
    columns (none if ``x`` is shorter than the window).
    """
    taps = np.atleast_2d(np.asarray(taps, dtype=float))
    width = taps.shape[1]
    m = len(x) - width + 1
    if m <= 0:
        return np.empty((taps.shape[0], 0))
    out = taps[:, :1] * x[:m]
    for k in range(1, width):
        out += taps[:, k : k + 1] * x[k : k + m]
    return out
