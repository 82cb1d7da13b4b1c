"""Overflow-safe column statistics for values anywhere in the float range.

Squares of values beyond ~1e154 (and sums of values near 1e308) overflow, which turns a plain
``std`` into inf and everything downstream (z-scores, k-means++ probabilities, CMA-ES step
sizes) into NaN. These helpers compute the usual result whenever it is finite, bit for bit, and
otherwise the moments of ``A / c`` times ``c`` for a power of two ``c`` per column (exact).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def mean_std(A: FloatArray, axis: int = 0) -> tuple[FloatArray, FloatArray]:
    """``(A.mean(axis), A.std(axis))``, finite for any finite ``A``."""
    with np.errstate(over="ignore", invalid="ignore"):
        mean = A.mean(axis=axis)
        std = A.std(axis=axis)
    if np.all(np.isfinite(mean)) and np.all(np.isfinite(std)):
        return mean, std
    big = np.max(np.abs(A), axis=axis, keepdims=True)
    c = np.ldexp(1.0, np.frexp(big)[1] - 1)  # |A / c| < 2, c <= 2**1023
    B = A / c
    c = np.squeeze(c, axis=axis)
    return B.mean(axis=axis) * c, B.std(axis=axis) * c
