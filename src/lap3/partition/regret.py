"""Regret-analysis maths: estimators of L_k, c_k and z_k (appendix B, F.1, F.2).

The regret bound of Theorem 1 is stated for regions Omega_k that are *(z_k, c_k)-diluted*.
With the CDF of appendix B.1, eqn. (2), in the paper's maximisation convention,

    F_k(y) := P[f(x) <= g_k^* - y | x in Omega_k],   g_k^* := sup_{Omega_k} f,

a region is (z_k, c_k)-diluted when (appendix B.3, proof of Lemma 2)

    F_k(y) <= 1 - (y / c_k)^d   for y in [0, c_k (1 - z_k)^{1/d}],

equivalently (eqn. 12)

    F_k^{-1}(z) <= c_k (1 - z)^{1/d}   for all z in [z_k, 1].

Estimators (appendix F.1 / F.2). Take the best sample of the region as the "optimum" g_k^* and
let y_(1) <= ... <= y_(m) be the sorted gaps g_k^* - f(x_i) of the m *remaining* samples. The
empirical survival function F_hat(y) = #{i: y_i > y} / m has F_hat^{-1}(1 - i/m) = y_(i), so
eqn. 12 evaluated at the empirical quantile points z = 1 - i/m reads

    y_(i) <= c_k (i/m)^{1/d}   for every i with i/m <= 1 - z_k.

* c_k at a given z_k (F.1 uses z_k = 0.5) is the smallest c satisfying it:
  ``c_k = max_{1 <= i <= floor(m (1 - z_k))} y_(i) / (i/m)^{1/d}``  (:func:`c_k_estimate`).
* z_k at a fixed c_k (F.2, figure 9) is the smallest z_k satisfying it:
  ``z_k = 1 - i*/m`` with ``i* = max{i : y_(j) <= c_k (j/m)^{1/d} for all j <= i}`` (0 if the
  closest sample already violates it, giving z_k = 1)  (:func:`z_k_estimate`).

The two are consistent: ``z_k_estimate(v, c_k_estimate(v, z)) <= z``.

L_k (appendix B.2, eqn. 7; F.1) is the largest pairwise ratio |f(x) - f(x')| / ||x - x'||_2
over the region's samples (:func:`lipschitz_estimate`).

Convention: this package minimises, so every function here takes *values as stored* (lower is
better); the gap of a sample is ``value - min(value)``, which equals the paper's
g_k^* - f(x) with utility f = -value. L_k, c_k and z_k are therefore identical in both
conventions. The dimension d defaults to the dimension of x (the diagnostics work in x-space).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from lap3.space import FloatArray

_CHUNK_ELEMENTS = 2_000_000  # float64 elements per chunk of pairwise differences (~16 MB)


# -- input checks --------------------------------------------------------------------------
def _check_values(f: ArrayLike, name: str = "f") -> FloatArray:
    v = np.asarray(f, dtype=float)
    if v.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D array of values, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name}: values must be finite (found NaN or inf)")
    return v


def _check_points(X: ArrayLike, n: int) -> FloatArray:
    A = np.asarray(X, dtype=float)
    if A.ndim == 1:
        A = A[:, None]
    if A.ndim != 2:
        raise ValueError(f"X: expected shape (n, d), got {A.shape}")
    if A.shape[0] != n:
        raise ValueError(f"X has {A.shape[0]} rows but f has {n} values")
    if not np.all(np.isfinite(A)):
        raise ValueError("X: points must be finite (found NaN or inf)")
    return A


def _check_dim(dim: int) -> int:
    if isinstance(dim, bool) or not isinstance(dim, int | np.integer) or dim < 1:
        raise ValueError(f"dim: expected an integer >= 1, got {dim!r}")
    return int(dim)


def _check_z(z: float) -> float:
    if not (isinstance(z, int | float) and 0.0 <= z < 1.0):
        raise ValueError(f"z_k: expected a number in [0, 1), got {z!r}")
    return float(z)


# -- estimators ----------------------------------------------------------------------------
def lipschitz_estimate(X: ArrayLike, f: ArrayLike, *, tol: float = 1e-12) -> float:
    """Empirical Lipschitz constant L_k: max pairwise |f(x) - f(x')| / ||x - x'||_2.

    Appendix F.1 ("check all pairwise Lipschitz constants between existing samples"), for the
    condition of eqn. 7 (appendix B.2). The estimate is a lower bound of the true constant of
    any function that generated the data. Distances are computed exactly (no Gram-matrix
    cancellation) in chunks, so a few thousand points in hundreds of dimensions are fine.

    Args:
        X: Points, shape (n, d) (or (n,) for 1-D).
        f: Values, shape (n,).
        tol: Pairs closer than or at this distance (coincident points) are ignored.

    Returns:
        The estimate; NaN when there is no pair of distinct points (n < 2 or all coincident).

    Raises:
        ValueError: On mismatched shapes, NaN/inf inputs or a negative ``tol``.
    """
    v = _check_values(f)
    A = _check_points(X, v.size)
    if not (np.isfinite(tol) and tol >= 0):
        raise ValueError(f"tol: expected a finite number >= 0, got {tol!r}")
    n, d = A.shape
    best = -np.inf
    rows = max(1, _CHUNK_ELEMENTS // max(1, n * d))
    for a in range(0, n - 1, rows):
        b = min(a + rows, n - 1)
        # pairs (i, j) with a <= i < b and j > i: compare the chunk with X[a+1:]
        diff = A[a:b, None, :] - A[None, a + 1 :, :]
        dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
        df = np.abs(v[a:b, None] - v[None, a + 1 :])
        i = np.arange(a, b)[:, None]
        j = np.arange(a + 1, n)[None, :]
        ok = (j > i) & (dist > tol)
        if ok.any():
            best = max(best, float(np.max(df[ok] / dist[ok])))
    return float(best) if np.isfinite(best) else float("nan")


def sorted_gaps(f: ArrayLike) -> FloatArray:
    """Sorted gaps y_(1) <= ... <= y_(m) of the samples other than the best (appendix F.1).

    The best (lowest) value plays the region's optimum g_k^*; one copy of it is removed and the
    gaps ``value - best`` of the m = n - 1 remaining samples are returned sorted.

    Args:
        f: Values as stored (lower is better), shape (n,), finite.

    Returns:
        Array of shape (n - 1,) (empty for n <= 1).
    """
    v = np.sort(_check_values(f))
    return v[1:] - v[0] if v.size else v


def _c_from_gaps(gaps: FloatArray, z_k: float, dim: int) -> float:
    m = gaps.size
    k = int(np.floor(m * (1.0 - z_k) + 1e-9))
    if k < 1:
        return float("nan")
    q = np.arange(1, k + 1) / m
    return float(np.max(gaps[:k] / q ** (1.0 / dim)))


def _z_from_gaps(gaps: FloatArray, c_k: float, dim: int) -> float:
    m = gaps.size
    if m == 0:
        return float("nan")
    q = np.arange(1, m + 1) / m
    ok = gaps <= c_k * q ** (1.0 / dim) * (1 + 1e-12)
    istar = m if ok.all() else int(np.argmin(ok))  # leading run of satisfied points
    return float(1.0 - istar / m)


def c_k_estimate(f: ArrayLike, z_k: float = 0.5, *, dim: int) -> float:
    """Estimate c_k of a region for a given z_k (appendix F.1, with z_k = 0.5 there).

    Implements ``c_k = max_{1 <= i <= floor(m (1 - z_k))} y_(i) / (i/m)^{1/d}``: the smallest c
    for which the dilution condition of eqn. 12 (appendix B.3) holds at the empirical quantile
    points, with the region's best sample as the optimum and the m remaining samples giving
    the gaps y_(i) (see the module docstring).

    Args:
        f: Values of the region's samples as stored (lower is better), shape (n,).
        z_k: The z_k at which c_k is estimated, in [0, 1).
        dim: The dimension d of the region.

    Returns:
        The estimate, in units of f; NaN when fewer than one remaining sample falls in the
        range i/m <= 1 - z_k (e.g. n = 1, or n = 2 with z_k > 0).

    Raises:
        ValueError: On a non-1-D or non-finite ``f``, ``z_k`` outside [0, 1) or a bad ``dim``.
    """
    return _c_from_gaps(sorted_gaps(f), _check_z(z_k), _check_dim(dim))


def z_k_estimate(f: ArrayLike, c_k: float, *, dim: int) -> float:
    """Estimate z_k of a region for a fixed c_k (appendix F.2, figure 9).

    Implements ``z_k = 1 - i*/m`` with ``i* = max{i : y_(j) <= c_k (j/m)^{1/d} for j <= i}``:
    the smallest z_k for which eqn. 12 (appendix B.3) holds at the empirical quantile points
    (see the module docstring). Smaller is better (less diluted); 1 means even the closest
    remaining sample is worse than the bound allows.

    Args:
        f: Values of the region's samples as stored (lower is better), shape (n,).
        c_k: The fixed c_k (units of f), > 0.
        dim: The dimension d of the region.

    Returns:
        The estimate in [0, 1]; NaN for n <= 1.

    Raises:
        ValueError: On a non-1-D or non-finite ``f``, a non-positive ``c_k`` or a bad ``dim``.
    """
    if not (isinstance(c_k, int | float) and np.isfinite(c_k) and c_k > 0):
        raise ValueError(f"c_k: expected a finite number > 0, got {c_k!r}")
    return _z_from_gaps(sorted_gaps(f), float(c_k), _check_dim(dim))


def z_k_over_time(values: ArrayLike, c_values: Sequence[float], *, dim: int,
                  window: int = 50) -> tuple[FloatArray, FloatArray]:
    """z_k over time on consecutive windows of samples (appendix F.2).

    F.2 estimates z_k "using 50 samples (in between each dynamic re-partitioning of the space)
    at each timestep in intervals of 50": the sample sequence is cut into consecutive windows
    of ``window`` samples and :func:`z_k_estimate` is applied to each window (its best sample
    as the optimum) for each fixed c_k. A trailing partial window is dropped.

    Args:
        values: Told values in order (lower is better), shape (T,).
        c_values: The fixed c_k values.
        dim: The dimension d.
        window: Samples per window (>= 2).

    Returns:
        ``(t, z)``: ``t[w]`` is the number of samples at the end of window w, shape (W,);
        ``z[w, j]`` is z_k for ``c_values[j]``, shape (W, len(c_values)).
    """
    v = _check_values(values, "values")
    d = _check_dim(dim)
    if isinstance(window, bool) or not isinstance(window, int) or window < 2:
        raise ValueError(f"window: expected an integer >= 2, got {window!r}")
    cs = [float(c) for c in c_values]
    if not cs or not all(np.isfinite(c) and c > 0 for c in cs):
        raise ValueError(f"c_values: expected finite numbers > 0, got {c_values!r}")
    nw = v.size // window
    t = (np.arange(nw) + 1) * window
    z = np.empty((nw, len(cs)))
    for w in range(nw):
        gaps = sorted_gaps(v[w * window : (w + 1) * window])
        z[w] = [_z_from_gaps(gaps, c, d) for c in cs]
    return t.astype(float), z
