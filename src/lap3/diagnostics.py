"""Per-region regret diagnostics of a LaP3 run, and a recorder for figure 9 (appendix B, F.1, F.2).

The estimators themselves (and the definitions) are in :mod:`lap3.partition.regret`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lap3.partition.regret import (
    _c_from_gaps,
    _check_dim,
    _check_z,
    _z_from_gaps,
    c_k_estimate,
    lipschitz_estimate,
    sorted_gaps,
    z_k_estimate,
    z_k_over_time,
)
from lap3.partition.view import Partitioned, PartitionView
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



# -- LaP3 regions --------------------------------------------------------------------------
def _view(opt: Any) -> PartitionView | None:
    return opt.partition if isinstance(opt, Partitioned) else None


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
    view = _view(opt)
    if view is None:
        raise ValueError("region_diagnostics: the optimiser has no partition tree yet "
                         "(needs a LaP3-type optimiser after its first rebuild)")
    zk = _check_z(z_k)
    d = _check_dim(int(opt.dim) if dim is None else dim)
    cs = [float(c) for c in c_values]
    if not all(np.isfinite(c) and c > 0 for c in cs):
        raise ValueError(f"c_values: expected finite numbers > 0, got {c_values!r}")
    X_all = np.asarray(opt.store.X, dtype=float)
    values = np.asarray(opt.store.clean_values(), dtype=float)  # not the tree's (novelty) bonus
    out: list[dict[str, Any]] = []
    for leaf in view.leaves(expand):
        idx = leaf.indices
        rows = np.array(view.leaf_rows(leaf), dtype=np.intp)
        vals = values[rows]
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
        view = _view(opt)
        tree = None if view is None else view.tree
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
