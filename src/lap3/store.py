"""Append-only storage of every evaluated sample (docs/algorithm.md §1: LaP3 keeps all samples).

Arrays grow by doubling, so adding a sample is amortised O(1) (the authors' per-sample
``np.concatenate`` made a run O(n^2); docs/pitfalls.md §5).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def rank_safe(values: FloatArray) -> FloatArray:
    """Map non-finite values to finite ones that keep their rank (minimisation).

    NaN and +inf become worse than the worst finite value, -inf better than the best, each by
    ``max(1, span)`` of the finite values (capped at the largest float, so values near 1e308
    never become inf). All non-finite gives zeros. This is the one place where the "NaN ranks
    worst" rule of the conventions is implemented.
    """
    v = np.asarray(values, dtype=float)
    finite = np.isfinite(v)
    if finite.all():
        return v
    if not finite.any():
        out = np.zeros_like(v)
        out[np.isneginf(v)] = -1.0
        return out
    lo, hi = float(v[finite].min()), float(v[finite].max())
    out = v.copy()
    worst, best = _outside(lo, hi)
    out[np.isnan(v) | np.isposinf(v)] = worst
    out[np.isneginf(v)] = best
    return out


_FMAX = float(np.finfo(float).max)


def _outside(lo: float, hi: float) -> tuple[float, float]:
    """Finite stand-ins for +inf/NaN and -inf: ``max(1, hi - lo)`` beyond the finite range."""
    margin = max(1.0, hi - lo)  # Python floats overflow to inf, without a warning
    return min(hi + margin, _FMAX), max(lo - margin, -_FMAX)


class SampleStore:
    """All told samples: points ``X`` (n, D), raw values (n,), optional features (n, F)."""

    def __init__(self, dim: int) -> None:
        self.dim = dim
        self._X = np.empty((64, dim))
        self._v = np.empty(64)
        self._F: FloatArray | None = None
        self.n = 0
        self._best = -1  # index of the best sample (NaN counts as +inf)
        self._lo = np.inf  # finite min and max, for rank_safe_batch
        self._hi = -np.inf

    def _grow(self, need: int) -> None:
        cap = self._X.shape[0]
        if need <= cap:
            return
        new = max(need, 2 * cap)
        X = np.empty((new, self.dim))
        X[: self.n] = self._X[: self.n]
        v = np.empty(new)
        v[: self.n] = self._v[: self.n]
        self._X, self._v = X, v
        if self._F is not None:
            F = np.empty((new, self._F.shape[1]))
            F[: self.n] = self._F[: self.n]
            self._F = F

    def check_features(self, features: FloatArray | None) -> None:
        """Raise a ValueError unless a batch with these features (n, F) or None can be added:
        every batch has features or none does, always of the same width."""
        if features is not None:
            if self._F is None:
                if self.n > 0:
                    raise ValueError(
                        "features: earlier samples were told without features; tell features "
                        "for every batch or for none"
                    )
            elif features.shape[1] != self._F.shape[1]:
                raise ValueError(
                    f"features: expected {self._F.shape[1]} features per sample (as before), "
                    f"got {features.shape[1]}"
                )
        elif self._F is not None:
            raise ValueError("features: earlier batches had features; this one has none")

    def add(self, X: FloatArray, values: FloatArray, features: FloatArray | None) -> NDArray[np.intp]:
        """Append a batch; returns the indices the samples got."""
        m = X.shape[0]
        self.check_features(features)
        if m == 0:
            return np.arange(self.n, self.n)
        if features is not None and self._F is None:
            self._F = np.empty((self._X.shape[0], features.shape[1]))
        self._grow(self.n + m)
        sl = slice(self.n, self.n + m)
        self._X[sl] = X
        self._v[sl] = values
        if features is not None and self._F is not None:
            self._F[sl] = features
        self.n += m
        key = np.where(np.isnan(values), np.inf, values)
        j = int(np.argmin(key))
        if self._best < 0 or key[j] < self._key(self._best):
            self._best = sl.start + j
        fin = values[np.isfinite(values)]
        if fin.size:
            self._lo = min(self._lo, float(fin.min()))
            self._hi = max(self._hi, float(fin.max()))
        return np.arange(sl.start, sl.stop)

    @property
    def finite_range(self) -> tuple[float, float]:
        """(min, max) of the finite values told so far ((inf, -inf) if none)."""
        return self._lo, self._hi

    def _key(self, i: int) -> float:
        v = float(self._v[i])
        return np.inf if np.isnan(v) else v

    def rank_safe_batch(self, values: FloatArray) -> FloatArray:
        """:func:`rank_safe` of a batch relative to all stored values, in O(batch) time."""
        v = np.asarray(values, dtype=float)
        if np.isfinite(v).all():
            return v
        if not np.isfinite(self._lo):
            return rank_safe(v)
        out = v.copy()
        worst, best = _outside(self._lo, self._hi)
        out[np.isnan(v) | np.isposinf(v)] = worst
        out[np.isneginf(v)] = best
        return out

    @property
    def X(self) -> FloatArray:
        """Points, shape (n, D) (a view)."""
        return self._X[: self.n]

    @property
    def values(self) -> FloatArray:
        """Raw values as told, shape (n,) (a view)."""
        return self._v[: self.n]

    @property
    def features(self) -> FloatArray | None:
        """Features, shape (n, F), or None if none were told."""
        return None if self._F is None else self._F[: self.n]

    def clean_values(self) -> FloatArray:
        """Values with non-finite entries mapped by :func:`rank_safe`."""
        return rank_safe(self.values)

    def best_index(self) -> int:
        """Index of the best (lowest) sample; -1 when empty."""
        return self._best
