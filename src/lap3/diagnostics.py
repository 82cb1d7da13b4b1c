"""Regret-analysis diagnostics: per-region L_k, c_k and z_k (appendix B, F.1, F.2).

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
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from lap3.space import FloatArray

__all__ = [
    "DiagnosticsRecorder",
    "c_k_estimate",
    "lipschitz_estimate",
    "region_diagnostics",
    "sorted_gaps",
    "z_k_estimate",
    "z_k_over_time",
]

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


# -- LaP3 regions --------------------------------------------------------------------------
def _leaves(opt: Any, expand: bool) -> list[Any]:
    tree = opt.tree
    if expand:
        return list(tree.build_all())
    out: list[Any] = []
    stack = [tree.root]
    while stack:
        node = stack.pop()
        if node.children is None:
            out.append(node)
        else:
            stack.extend(reversed(node.children))
    return out


def region_diagnostics(opt: Any, *, z_k: float = 0.5, c_values: Sequence[float] = (),
                       dim: int | None = None, expand: bool = True) -> list[dict[str, Any]]:
    """Per-leaf L_k, c_k (and optionally z_k) of a LaP3/LaMCTS optimiser's current tree.

    Computed in x-space on each leaf's samples at the last rebuild (appendix F.1), with values
    as stored (minimisation; the tree's utilities negated). Expanding the tree
    (``expand=True``) splits nodes the lazy tree has not split yet; splits are deterministic
    per node, so this does not change the optimiser's later asks, only costs time.

    Args:
        opt: A :class:`lap3.optimizers.lap3.LaP3` (or subclass) after at least one rebuild.
        z_k: The z_k at which c_k is estimated (F.1: 0.5).
        c_values: Fixed c_k values for which z_k is also reported (F.2).
        dim: Dimension d for c_k/z_k (default: the optimiser's dimension).
        expand: Report the leaves of the fully built tree (True) or the current frontier.

    Returns:
        One dict per leaf, in breadth-first order (``expand=True``) or depth-first otherwise:
        ``path`` (tuple, 0 = good child), ``depth``, ``n`` (samples at build time),
        ``n_visits`` (including samples credited since), ``best_value``, ``mean_value``,
        ``worst_value``, ``L_k``, ``c_k``, ``z_k`` (dict c -> z_k), ``rows`` (store rows) and
        ``gaps`` (sorted gaps, see :func:`sorted_gaps`).

    Raises:
        ValueError: If ``opt`` has no tree (no rebuild yet) or an argument is invalid.
    """
    tree = getattr(opt, "tree", None)
    if tree is None or not hasattr(opt, "_tree_rows"):
        raise ValueError("region_diagnostics: the optimiser has no partition tree yet "
                         "(needs a LaP3-type optimiser after its first rebuild)")
    zk = _check_z(z_k)
    d = _check_dim(int(opt.dim) if dim is None else dim)
    cs = [float(c) for c in c_values]
    if not all(np.isfinite(c) and c > 0 for c in cs):
        raise ValueError(f"c_values: expected finite numbers > 0, got {c_values!r}")
    X_all = np.asarray(opt.store.X, dtype=float)
    out: list[dict[str, Any]] = []
    for leaf in _leaves(opt, expand):
        idx = leaf.indices
        rows = np.asarray(opt._tree_rows[idx], dtype=np.intp)
        vals = -np.asarray(tree.utility[idx], dtype=float)
        gaps = sorted_gaps(vals)
        out.append({
            "path": tuple(leaf.path),
            "depth": len(leaf.path),
            "n": int(idx.size),
            "n_visits": int(leaf.n),
            "best_value": float(vals.min()),
            "mean_value": float(vals.mean()),
            "worst_value": float(vals.max()),
            "L_k": lipschitz_estimate(X_all[rows], vals),
            "c_k": _c_from_gaps(gaps, zk, d),
            "z_k": {c: _z_from_gaps(gaps, c, d) for c in cs},
            "rows": rows,
            "gaps": gaps,
        })
    return out


class DiagnosticsRecorder:
    """Callback-style recorder of per-leaf diagnostics over a run (figure 9 style plots).

    Call :meth:`record` after each ``tell`` (or as often as wanted), or pass the recorder as
    the ``callback`` of :func:`lap3.minimize` / :class:`lap3.Planner`, which calls it with the
    partial result after every batch. Leaf statistics depend only on the tree, so they are
    computed once per rebuild and shared by later snapshots.

    Example::

        rec = DiagnosticsRecorder()
        lap3.minimize(f, bounds, 500, callback=rec)
        rec.plot("diagnostics.png")

    or by hand::

        rec = DiagnosticsRecorder()
        for _ in range(20):
            X = opt.ask(5)
            opt.tell(X, f(X))
            rec.record(opt)
        rec.plot("diagnostics.png")

    Args:
        z_k: The z_k at which c_k is estimated (appendix F.1: 0.5).
        c_values: Fixed c_k values for the z_k curves (appendix F.2); empty: chosen at plot
            time from the quartiles of the recorded c_k estimates.
        dim: Dimension d (default: the optimiser's).
        expand: Passed to :func:`region_diagnostics`.

    Attributes:
        snapshots: One dict per call: ``n_told``, ``epoch`` (tree identity counter; -1 while
            there is no tree) and ``leaves`` (the list from :func:`region_diagnostics`).
    """

    def __init__(self, *, z_k: float = 0.5, c_values: Sequence[float] = (),
                 dim: int | None = None, expand: bool = True) -> None:
        self.z_k = _check_z(z_k)
        self.c_values = [float(c) for c in c_values]
        if not all(np.isfinite(c) and c > 0 for c in self.c_values):
            raise ValueError(f"c_values: expected finite numbers > 0, got {c_values!r}")
        self.dim = None if dim is None else _check_dim(dim)
        self.expand = expand
        self.snapshots: list[dict[str, Any]] = []
        self._cache_tree: Any = None
        self._cache_leaves: list[dict[str, Any]] = []
        self._n_trees = 0

    def record(self, opt: Any) -> dict[str, Any]:
        """Append and return a snapshot of ``opt`` (empty ``leaves`` before the first rebuild)."""
        tree = getattr(opt, "tree", None)
        if tree is None:
            leaves: list[dict[str, Any]] = []
            epoch = -1
        else:
            if tree is not self._cache_tree:
                self._cache_leaves = region_diagnostics(
                    opt, z_k=self.z_k, c_values=self.c_values, dim=self.dim, expand=self.expand)
                self._cache_tree = tree
                self._n_trees += 1
            leaves = self._cache_leaves
            epoch = self._n_trees
        snap = {"n_told": int(opt.n_told), "epoch": epoch, "leaves": leaves,
                "dim": self.dim if self.dim is not None else int(opt.dim)}
        self.snapshots.append(snap)
        return snap

    def __call__(self, result: Any) -> None:
        """The :func:`lap3.minimize` callback: record ``result.optimizer`` (never stops the run)."""
        self.record(result.optimizer)

    def _auto_c_values(self) -> list[float]:
        if self.c_values:
            return self.c_values
        cks = np.array([lf["c_k"] for s in self.snapshots for lf in s["leaves"]], dtype=float)
        cks = cks[np.isfinite(cks) & (cks > 0)]
        if cks.size == 0:
            return [1.0]
        return sorted({float(c) for c in np.quantile(cks, [0.25, 0.5, 0.75])})

    def history(self, c_values: Sequence[float] | None = None) -> dict[str, FloatArray]:
        """Per-snapshot summaries across leaves (NaN where undefined).

        Args:
            c_values: Fixed c_k values for z_k (default: the recorder's, or automatic).

        Returns:
            ``n_told`` (S,), ``n_leaves`` (S,), ``c_values`` (C,), ``z_mean``/``z_std`` (S, C)
            (z_k across leaves with >= 2 samples), ``c_mean``/``c_max`` (S,),
            ``L_mean``/``L_max`` (S,).
        """
        cs = [float(c) for c in (c_values if c_values is not None else self._auto_c_values())]
        S = len(self.snapshots)
        z_mean = np.full((S, len(cs)), np.nan)
        z_std = np.full((S, len(cs)), np.nan)
        stats = {k: np.full(S, np.nan) for k in ("c_mean", "c_max", "L_mean", "L_max")}
        for s, snap in enumerate(self.snapshots):
            lv = [lf for lf in snap["leaves"] if lf["gaps"].size > 0]
            if lv:
                zs = np.array([[_z_from_gaps(lf["gaps"], c, snap["dim"]) for c in cs] for lf in lv])
                z_mean[s], z_std[s] = zs.mean(axis=0), zs.std(axis=0)
            for key, name in (("c_k", "c"), ("L_k", "L")):
                a = np.array([lf[key] for lf in snap["leaves"]], dtype=float)
                a = a[np.isfinite(a)]
                if a.size:
                    stats[f"{name}_mean"][s], stats[f"{name}_max"][s] = a.mean(), a.max()
        return {"n_told": np.array([s["n_told"] for s in self.snapshots], dtype=float),
                "n_leaves": np.array([len(s["leaves"]) for s in self.snapshots], dtype=float),
                "c_values": np.array(cs), "z_mean": z_mean, "z_std": z_std, **stats}

    def plot(self, path: str | Path, c_values: Sequence[float] | None = None) -> Path:
        """Write a figure-9-style PNG: z_k (mean +- std over leaves) vs evaluations per c_k,
        next to c_k (z_k fixed) and L_k over time.

        Args:
            path: Output file.
            c_values: Fixed c_k values (default: the recorder's, or automatic).

        Returns:
            The path written.

        Raises:
            ImportError: If matplotlib is not installed.
            ValueError: If nothing has been recorded.
        """
        if not self.snapshots:
            raise ValueError("DiagnosticsRecorder.plot: nothing recorded yet (call record(opt))")
        from lap3.pictures import new_figure, save_figure

        h = self.history(c_values)
        t = h["n_told"]
        fig = new_figure((10, 4))
        ax0, ax1 = fig.subplots(1, 2)
        for j, c in enumerate(h["c_values"]):
            m, s = h["z_mean"][:, j], h["z_std"][:, j]
            (line,) = ax0.plot(t, m, label=f"c_k = {c:.3g}")
            ax0.fill_between(t, m - s, m + s, color=line.get_color(), alpha=0.2)
        ax0.set_xlabel("evaluations")
        ax0.set_ylabel("estimated z_k")
        ax0.set_ylim(-0.05, 1.05)
        ax0.set_title("z_k for fixed c_k (appendix F.2)")
        ax0.legend(fontsize=8)
        ax1.plot(t, h["c_mean"], label=f"mean c_k (z_k={self.z_k:g})")
        ax1.plot(t, h["c_max"], "--", label="max c_k")
        ax1.plot(t, h["L_mean"], label="mean L_k")
        ax1.plot(t, h["L_max"], "--", label="max L_k")
        ax1.set_xlabel("evaluations")
        ax1.set_title("per-leaf c_k and L_k (appendix F.1)")
        ax1.legend(fontsize=8)
        return save_figure(fig, path)
