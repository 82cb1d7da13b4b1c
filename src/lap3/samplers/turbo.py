"""TuRBO inside the selected leaf: the alternative inner solver (appendix F.8, table 21).

TuRBO-1 (Eriksson et al. 2019, "Scalable Global Optimization via Local Bayesian Optimization";
the inner solver of the original LaMCTS) keeps a trust region, a box of side ``length`` (in unit
coordinates) around the best point, stretched per coordinate by a Gaussian process's ARD
length scales. Each batch is chosen by Thompson sampling: joint posterior draws over candidate
points that perturb a random subset of the centre's coordinates (probability min(1, 20/D) each),
one candidate per draw. After ``succ_tol`` improving batches the side doubles (up to
``length_max``); after ``fail_tol`` batches without improvement it halves, and a region whose side
falls below ``length_min`` is dropped (TuRBO's restart; the next visit starts a new one).

In LaP3 (:class:`lap3.samplers.InnerSampler` protocol) a trust region belongs to the leaf where it
started, like a persistent CMA-ES run: it is fitted on the leaf's samples plus its own
evaluations, and after a rebuild it continues in whichever leaf holds its best sample. The GP is
:class:`lap3.samplers.gp.MaternGP` (Matern 5/2 ARD plus a noise term, targets standardised:
scikit-learn's model, with a faster gradient for many dimensions). With ``fit="fresh"``
(the default) its hyperparameters are fitted at every batch from TuRBO-1's initial values, as the
reference code does; ``fit="warm"`` refits every ``refit_every`` new points from the last fit and
the defaults, at about half the wall time. Each batch of ``batch`` candidates is drawn at once
and handed out across asks.

A region dropped for its small side has spent its best point. When the tree selects a leaf whose
best sample is spent, the leaf gets TuRBO-1's restart instead of a new region in the basin just
exhausted: a region with its own scrambled-Sobol design of ``restart_design`` points over the
whole box, whose GP sees its own points only. The restart stays tied to the spent point, so the
leaf keeps feeding it while its best is worse than the basin's. ``restart_design=0`` restarts at
the leaf's best point with the leaf's samples (docs/algorithm.md §6).

A box is mapped to the unit cube; an unbounded space uses x0 +- 2 sigma0 as its unit box (the
trust region may leave it).
"""

from __future__ import annotations

import math
import warnings
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize
from scipy.stats import qmc

from lap3.samplers import LeafContext
from lap3.samplers.gp import MaternGP
from lap3.space import FloatArray, Space

_HYPER_ITERS = 15  # L-BFGS iterations per start of a warm hyperparameter refit
_FRESH_ITERS = 50  # L-BFGS iterations of a fresh fit (the reference: 50 Adam steps)
FITS = ("fresh", "warm")
"""The GP hyperparameter fits of :class:`TuRBOSampler`."""


def _default_gp(d: int, noise: float = 1e-3,
                    noise_bounds: tuple[float, float] = (1e-6, 0.1)) -> MaternGP:
    """TuRBO's GP: output scale 1 in [0.05, 20], ARD Matern 5/2 length scales 0.5 in [0.005, 2]
    (unit cube), noise in ``noise_bounds`` (standardised targets). TuRBO-1's authors' code sets
    the noise to 0.005 in [5e-4, 0.2] (:data:`_REFERENCE_NOISE`)."""
    theta = np.log(np.r_[1.0, np.full(d, 0.5), noise])
    bounds = np.log(np.vstack([(0.05, 20.0), np.tile((0.005, 2.0), (d, 1)), noise_bounds]))
    return MaternGP(theta, bounds)


_REFERENCE_NOISE: tuple[float, tuple[float, float]] = (5e-3, (5e-4, 0.2))


class _TwoStartLBFGS:
    """The GP optimiser protocol (:data:`lap3.samplers.gp.Optimizer`): ``iters`` L-BFGS
    iterations from the previous hyperparameters and from the defaults, keeping the better
    marginal likelihood (a warm start alone can stay stuck in the degenerate
    all-short-length-scale mode). Started at the defaults themselves, it is one start."""

    def __init__(self, default_theta: FloatArray, iters: int = _HYPER_ITERS) -> None:
        self.default_theta = default_theta
        self.iters = int(iters)

    def __call__(self, obj_func: Any, initial_theta: FloatArray,
                 bounds: FloatArray) -> tuple[FloatArray, float]:
        best: tuple[FloatArray, float] | None = None
        starts = [initial_theta]
        if not np.allclose(initial_theta, self.default_theta):
            starts.append(self.default_theta)
        for th in starts:
            res = minimize(obj_func, th, method="L-BFGS-B", jac=True, bounds=bounds,
                           options={"maxiter": self.iters})
            if best is None or float(res.fun) < best[1]:
                best = (res.x, float(res.fun))
        assert best is not None
        return best


@dataclass
class _Region:
    """One trust region (TuRBO-1 state)."""

    length: float
    best_value: float
    best_idx: int
    own: dict[int, tuple[FloatArray, float]] = field(default_factory=dict)  # store row -> (x, v)
    asked: dict[tuple[int, int], FloatArray] = field(default_factory=dict)  # (batch, k) -> x
    batches: dict[int, list[tuple[float, int]]] = field(default_factory=dict)  # (value, row)
    sizes: dict[int, int] = field(default_factory=dict)  # batch -> candidates handed out
    buffer: deque[tuple[FloatArray, int, int]] = field(default_factory=deque)
    theta: FloatArray | None = None  # the last fit's log hyperparameters (``fit="warm"``)
    since_fit: int = 0
    succ: int = 0
    fail: int = 0
    next_batch: int = 0
    origin: int = -1  # a restart: the store row of the spent point it restarts from

    @property
    def own_only(self) -> bool:
        """A restart's GP sees the region's own points only."""
        return self.origin >= 0

    @property
    def design_bid(self) -> int:
        """The batch holding a restart's design (its first; -1: no design)."""
        return 0 if self.origin >= 0 else -1


class TuRBOSampler:
    """TuRBO-1 trust regions in the selected leaf.

    Args:
        space: The search space.
        rng: The sampler's random stream (Sobol scrambling, perturbation masks, Thompson draws).
        batch: Candidates per Thompson-sampling batch (handed out over one or more asks).
        n_candidates: Candidate points per batch (None: min(100 D, 1000); TuRBO's 5000 cap
            makes the joint Thompson draw's Cholesky 100x dearer).
        max_points: GP training points at most (those closest to the centre).
        length_init, length_min, length_max: Trust-region side (unit cube) at the start, below
            which the region is dropped, and its cap (TuRBO: 0.8, 0.5**7, 1.6).
        succ_tol: Improving batches before the side doubles (TuRBO: 3).
        fail_tol: Batches without improvement before it halves (None: TuRBO's
            ceil(max(4 / batch, D / batch))).
        fit: ``"fresh"`` (hyperparameters fitted at every batch from TuRBO-1's initial values)
            or ``"warm"`` (every ``refit_every`` new points, from the last fit and the defaults).
        refit_every: New points between GP hyperparameter fits with ``fit="warm"``.
        max_regions: Trust regions kept at once (the worst dropped first).
        restart_design: Points of a restarted region's own design (0: restart at the leaf's
            best point).
    """

    def __init__(self, space: Space, rng: np.random.Generator, batch: int = 5,
                 n_candidates: int | None = None, max_points: int = 200,
                 length_init: float = 0.8, length_min: float = 0.5**7, length_max: float = 1.6,
                 succ_tol: int = 3, fail_tol: int | None = None, fit: str = "fresh",
                 refit_every: int = 20, max_regions: int = 8, restart_design: int = 20) -> None:
        if fit not in FITS:
            raise ValueError(f"fit: expected one of {FITS}, got {fit!r}")
        d = space.dim
        self.space = space
        self.rng = rng
        self.batch = int(batch)
        self.n_candidates = int(n_candidates) if n_candidates else min(100 * d, 1000)
        self.max_points = int(max_points)
        self.length_init, self.length_min, self.length_max = length_init, length_min, length_max
        self.succ_tol = int(succ_tol)
        self.fail_tol = int(fail_tol) if fail_tol else math.ceil(max(4.0 / batch, d / batch))
        self.fit = fit
        self.refit_every = int(refit_every)
        self.max_regions = int(max_regions)
        self.restart_design = int(restart_design)
        if space.lower is not None and space.upper is not None:
            self._lo, self._w = space.lower, space.upper - space.lower
        else:
            self._lo, self._w = space.x0 - 2.0 * space.sigma0, np.full(d, 4.0 * space.sigma0)
        self.regions: dict[int, _Region] = {}
        self._leaf_region: dict[tuple[int, ...], int] = {}
        self._next_id = 0
        self._spent: set[int] = set()  # store rows: best points of dropped regions

    # -- protocol ------------------------------------------------------------------------------
    def on_rebuild(self) -> None:
        """Regions follow their best sample into the new tree's leaves. Candidates drawn for
        the old leaves and not yet handed out are dropped (they may lie outside the new ones);
        a batch whose handed-out members are all told is then complete."""
        self._leaf_region.clear()
        for rid, region in list(self.regions.items()):
            # a restart design is not drawn for a leaf: it stays
            region.buffer = deque(it for it in region.buffer if it[1] == region.design_bid)
            for bid in [b for b, told in region.batches.items() if len(told) == region.sizes[b]]:
                told = region.batches.pop(bid)
                del region.sizes[bid]
                if rid in self.regions:
                    self._update(rid, region, *min(told), bid=bid)

    def reset(self) -> None:
        """Drop every trust region."""
        self.regions.clear()
        self._leaf_region.clear()
        self._spent.clear()

    def propose(self, ctx: LeafContext, n: int) -> tuple[FloatArray, list[Any]]:
        """``n`` candidates from the leaf's trust region (drawn in batches of ``batch``)."""
        rid = self._region_for(ctx)
        region = self.regions[rid]
        X = np.empty((n, self.space.dim))
        tokens: list[Any] = []
        for i in range(n):
            if not region.buffer:
                self._draw_batch(region, ctx)
            x, bid, k = region.buffer.popleft()
            region.asked[(bid, k)] = x
            region.sizes[bid] = region.sizes.get(bid, 0) + 1
            X[i] = x
            tokens.append((rid, bid, k))
        return X, tokens

    def observe(self, tokens: list[Any], values: FloatArray, indices: NDArray[np.intp]) -> None:
        """Record values; a batch whose handed-out candidates are all told updates its region."""
        for tok, v, idx in zip(tokens, values, indices, strict=True):
            rid, bid, k = tok
            region = self.regions.get(rid)
            if region is None:
                continue
            x = region.asked.pop((bid, k))
            region.own[int(idx)] = (x, float(v))
            region.since_fit += 1
            if bid == region.design_bid and v < region.best_value:  # a design point: at once
                region.best_value, region.best_idx = float(v), int(idx)
            told = region.batches.setdefault(bid, [])
            told.append((float(v), int(idx)))
            if len(told) == region.sizes[bid] and not any(b == bid for _, b, _ in region.buffer):
                del region.batches[bid], region.sizes[bid]
                self._update(rid, region, *min(told), bid=bid)

    # -- internals -----------------------------------------------------------------------------
    def _region_for(self, ctx: LeafContext) -> int:
        rid = self._leaf_region.get(ctx.key)
        if rid is not None and rid in self.regions:
            return rid
        best = int(np.argmax(ctx.utility))
        best_row = int(ctx.indices[best])
        spent = bool(self.restart_design) and best_row in self._spent
        if spent:  # the leaf's best is spent: its restart, wherever that has got to
            here = [r for r, reg in self.regions.items() if reg.origin == best_row]
        else:
            here = [r for r, reg in self.regions.items() if np.isin(reg.best_idx, ctx.indices)]
        if here:
            rid = min(here, key=lambda r: (self.regions[r].best_value, r))
        else:
            rid = self._next_id
            self._next_id += 1
            if spent:
                self.regions[rid] = _Region(self.length_init, math.inf, -1, origin=best_row)
                self._draw_design(self.regions[rid])
            else:
                self.regions[rid] = _Region(self.length_init, float(-ctx.utility[best]),
                                            best_row)
            if len(self.regions) > self.max_regions:  # the worst goes, restarts last
                worst = max((r for r in self.regions if r != rid),
                            key=lambda r: (self.regions[r].origin < 0,
                                           self.regions[r].best_value, r))
                del self.regions[worst]
        self._leaf_region[ctx.key] = rid
        return rid

    def _update(self, rid: int, region: _Region, batch_min: float, row: int, bid: int) -> None:
        """TuRBO's success / failure counters and side-length schedule, after batch ``bid``
        whose best value ``batch_min`` was found at store row ``row`` (a restart design is no
        batch of the schedule: :meth:`observe` has set the region's best from it)."""
        if bid == region.design_bid:
            return
        if batch_min < region.best_value - 1e-3 * abs(region.best_value):
            region.succ += 1
            region.fail = 0
        else:
            region.succ = 0
            region.fail += 1
        if batch_min < region.best_value:
            region.best_value, region.best_idx = batch_min, row
        if region.succ >= self.succ_tol:
            region.length = min(2.0 * region.length, self.length_max)
            region.succ = 0
        elif region.fail >= self.fail_tol:
            region.length /= 2.0
            region.fail = 0
        if region.length < self.length_min:  # TuRBO's restart: the next visit starts afresh
            self._spent.add(region.best_idx)
            del self.regions[rid]
            self._leaf_region = {k: r for k, r in self._leaf_region.items() if r != rid}

    def _training_data(self, region: _Region, ctx: LeafContext) -> tuple[FloatArray, FloatArray]:
        data: dict[int, tuple[FloatArray, float]] = {} if region.own_only else {
            int(i): (ctx.X[j], float(-ctx.utility[j])) for j, i in enumerate(ctx.indices)}
        data.update(region.own)
        U = (np.array([x for x, _ in data.values()]) - self._lo) / self._w
        y = np.array([v for _, v in data.values()])
        if y.size > self.max_points:
            centre = U[int(np.argmin(y))]
            keep = np.argsort(((U - centre) ** 2).sum(1), kind="stable")[: self.max_points]
            U, y = U[keep], y[keep]
        return U, y

    def _fit(self, region: _Region, U: FloatArray, y: FloatArray) -> MaternGP:
        d = U.shape[1]
        if self.fit == "fresh":  # every batch, from the reference's initial values alone
            gp = _default_gp(d, *_REFERENCE_NOISE)
            refit = False
            optimizer: _TwoStartLBFGS | None = _TwoStartLBFGS(gp.theta, _FRESH_ITERS)
        else:
            refit = region.theta is None or region.since_fit >= self.refit_every
            gp = _default_gp(d)
            default = gp.theta.copy()
            if region.theta is not None:
                gp.theta = region.theta.copy()
            optimizer = _TwoStartLBFGS(default) if refit else None
        gp.fit(U, y, optimizer)
        if refit:
            region.theta = gp.theta.copy()
            region.since_fit = 0
        return gp

    def _draw_batch(self, region: _Region, ctx: LeafContext) -> None:
        """Thompson sampling of ``batch`` candidates in the trust region."""
        U, y = self._training_data(region, ctx)
        d = U.shape[1]
        centre = U[int(np.argmin(y))]
        if y.size < 2 or np.ptp(y) == 0:
            ls = np.ones(d)
            gp = None
        else:
            gp = self._fit(region, U, y)
            ls = gp.length_scale
        w = ls / ls.mean()
        w = w / np.prod(w) ** (1.0 / d)
        lb, ub = centre - w * region.length / 2.0, centre + w * region.length / 2.0
        if self.space.bounded:
            lb, ub = np.clip(lb, 0.0, 1.0), np.clip(ub, 0.0, 1.0)
        m = self.n_candidates
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Sobol balance warning for m != 2^k
            sob = qmc.Sobol(d, scramble=True, seed=self.rng).random(m)
        pert = lb + (ub - lb) * sob
        mask = self.rng.random((m, d)) <= min(20.0 / d, 1.0)
        empty = ~mask.any(axis=1)
        mask[np.flatnonzero(empty), self.rng.integers(0, d, int(empty.sum()))] = True
        cand = np.where(mask, pert, centre)
        if ctx.region is not None:  # LaMCTS: keep candidates inside the leaf's region
            inside = ctx.region(self.space.clip(self._lo + cand * self._w))
            if inside.any():  # (a smaller batch when few are inside; none: unrestricted)
                cand = cand[inside]
                m = cand.shape[0]
        b = min(self.batch, m)
        if gp is None:
            pick = self.rng.choice(m, size=b, replace=False)
        else:
            pick = self._thompson(gp, cand, b)
        bid = region.next_batch
        region.next_batch += 1
        X = self.space.clip(self._lo + cand[pick] * self._w)
        for k, x in enumerate(X):
            region.buffer.append((x, bid, k))

    def _draw_design(self, region: _Region) -> None:
        """A restart's own design: ``restart_design`` scrambled-Sobol points in the unit box
        (TuRBO-1's restart)."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Sobol balance warning for n != 2^k
            sob = qmc.Sobol(self.space.dim, scramble=True, seed=self.rng).random(
                self.restart_design)
        bid = region.next_batch  # a restart's first batch: its design_bid
        assert bid == region.design_bid
        region.next_batch += 1
        for k, x in enumerate(self.space.clip(self._lo + sob * self._w)):
            region.buffer.append((x, bid, k))

    def _thompson(self, gp: MaternGP, cand: FloatArray, b: int) -> NDArray[np.intp]:
        """Indices of ``b`` distinct candidates, each the minimiser of one joint posterior draw."""
        mean, cov = gp.predict(cand, return_cov=True)
        m = cand.shape[0]
        jitter = 1e-8 * max(float(np.mean(np.diag(cov))), 1e-12)
        for _ in range(6):
            try:
                chol = np.linalg.cholesky(cov + jitter * np.eye(m))
                break
            except np.linalg.LinAlgError:
                jitter *= 100.0
        else:  # pragma: no cover - covariance hopeless: independent draws
            chol = np.diag(np.sqrt(np.clip(np.diag(cov), 0.0, None)))
        draws = mean[:, None] + chol @ self.rng.standard_normal((m, b))
        chosen: list[int] = []
        for j in range(b):
            col = draws[:, j].copy()
            col[chosen] = np.inf
            chosen.append(int(np.argmin(col)))
        return np.array(chosen, dtype=np.intp)
