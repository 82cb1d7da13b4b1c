"""Inner samplers: propose candidates inside the leaf the MCTS walk selected (SPEC 1.4).

One protocol (:class:`InnerSampler`) so that CMA-ES, uniform/Sobol and, later, TuRBO plug into
the same loop. A sampler sees a :class:`LeafContext` and returns candidates plus opaque tokens;
it is told each candidate's value through the same tokens.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.stats import qmc

from lap3._cma import CMAStream
from lap3.space import FloatArray, Space

RegionTest = Callable[[FloatArray], NDArray[np.bool_]]


@dataclass
class LeafContext:
    """What a sampler knows about the selected leaf.

    Attributes:
        key: Identifies the leaf within the current tree (its path).
        epoch: Tree rebuild counter.
        indices: Store rows of the leaf's samples.
        X: The leaf's points, shape (m, D).
        utility: Their utilities (higher is better), shape (m,).
        region: Tests whether candidate points lie in the leaf's region, or None when the
            latent is not computable from x (LaP3 on rollout features).
        holds_best: Whether the leaf held the best sample when the tree was built.
    """

    key: tuple[int, ...]
    epoch: int
    indices: NDArray[np.intp]
    X: FloatArray
    utility: FloatArray
    region: RegionTest | None
    holds_best: bool = False


class InnerSampler(Protocol):
    """Protocol of an inner solver."""

    def propose(self, ctx: LeafContext, n: int) -> tuple[FloatArray, list[Any]]:
        """``n`` candidates for the leaf and one token per candidate."""

    def observe(self, tokens: list[Any], values: FloatArray, indices: NDArray[np.intp]) -> None:
        """Values (minimised, finite) of earlier candidates, with their store rows."""

    def on_rebuild(self) -> None:
        """Called after the tree is rebuilt."""


def warm_start(X: FloatArray, utility: FloatArray, top_k: int, sigma_mult: float,
               sigma_min: float, fallback_sigma: float) -> tuple[FloatArray, float]:
    """Mean and step size from the leaf's best samples (SPEC 1.4, the authors' warm start).

    mean = the log-weighted recombination of the best <= ``top_k`` samples;
    sigma0 = max(sigma_min, mean per-coordinate std of those samples) * sigma_mult.
    """
    order = np.argsort(-utility, kind="stable")[: max(1, top_k)]
    top = X[order]
    k = top.shape[0]
    w = np.log(k + 0.5) - np.log(np.arange(1, k + 1))
    w /= w.sum()
    mean = w @ top
    spread = float(top.std(axis=0).mean()) if k >= 2 else 0.0
    if spread <= 0:
        spread = fallback_sigma
    return mean, max(sigma_min, spread) * sigma_mult


def _in_region(region: RegionTest | None, space: Space, n: int,
               draw: Callable[[int, float], FloatArray], tries: int) -> FloatArray:
    """Rejection sampling into the region (LaMCTS's restriction).

    ``draw(m, shrink)`` proposes m points with its spread scaled by ``shrink``; each round that
    hits too few points halves the spread, so small regions in high dimension are still found
    in a few rounds instead of by thousands of rejected draws.
    """
    if region is None:
        return space.clip(draw(n, 1.0))
    got: list[FloatArray] = []
    have = 0
    shrink = 1.0
    last = None
    for _ in range(tries):
        C = space.clip(draw(max(8 * n, 64), shrink))
        last = C
        ok = C[region(C)]
        if ok.size:
            got.append(ok)
            have += ok.shape[0]
        if have >= n:
            return np.concatenate(got)[:n]
        shrink *= 0.5
    # Region too small to hit: keep what was found, complete with the last (tightest) draws.
    assert last is not None
    return np.concatenate([*got, last])[:n]


@dataclass
class _Stream:
    cma: CMAStream
    best_idx: int
    best_value: float
    anchor: int


class CMAESSampler:
    """CMA-ES inside the leaf, warm-started from the leaf's best samples.

    Two modes:

    - ``persist=False`` (the authors' LaP3 and LaMCTS): every selection starts a fresh CMA-ES
      from :func:`warm_start` and takes its first candidates. A fresh CMA-ES's first generation
      is exactly N(mean, sigma0^2 I), so it is drawn directly instead of constructing a
      D-dimensional pycma object per sample (SPEC 5). With a region test the draws are
      rejection-sampled into the region (LaMCTS).
    - ``persist=True`` (lap3's default): the CMA-ES run started in a leaf is kept and continued
      whenever the walk returns to that leaf; after a rebuild a run follows its best sample into
      whichever new leaf holds it. Step size and covariance adaptation then survive rebuilds
      instead of restarting every ``repartition_every`` evaluations. A new run is started only
      in the leaf holding the best sample (or when none is alive); exploratory visits to other
      leaves draw from the warm-start Gaussian as in the authors' mode, so that exploration
      does not thrash the pool of runs.

    Args:
        space: The search space.
        rng: The sampler's random stream.
        popsize: CMA-ES population (None: 4 + 3 ln D).
        top_k: Samples used for the warm start (authors: 20).
        sigma_mult: Multiplier of the warm-start step size.
        sigma_min: Floor of the warm-start step size (authors: 1 for their unbounded tasks).
        persist: See above.
        max_streams: Most CMA-ES runs kept alive at once (worst dropped first).
        region_tries: Rejection rounds before giving up on the region.
        first_from_prior: Start the first persistent run at the space's x0 with its sigma0
            (where a plain CMA-ES starts) instead of from the leaf's best samples.
        first_wide: Give the first run at least the prior's step size.
    """

    def __init__(self, space: Space, rng: np.random.Generator, popsize: int | None = None,
                 top_k: int = 20, sigma_mult: float = 1.0, sigma_min: float = 0.0,
                 persist: bool = True, max_streams: int = 8, region_tries: int = 8,
                 first_from_prior: bool = False, first_wide: bool = False) -> None:
        self.space = space
        self.rng = rng
        self.popsize = popsize
        self.top_k = top_k
        self.sigma_mult = sigma_mult
        self.sigma_min = sigma_min
        self.persist = persist
        self.max_streams = max_streams
        self.region_tries = region_tries
        self.first_from_prior = first_from_prior
        self.first_wide = first_wide
        self.streams: dict[int, _Stream] = {}
        self._leaf_stream: dict[tuple[int, ...], int] = {}
        self._next_id = 0

    def on_rebuild(self) -> None:
        """Streams re-anchor at their best sample, which the new tree has placed in a leaf."""
        for s in self.streams.values():
            s.anchor = s.best_idx
        self._leaf_stream.clear()

    def reset(self) -> None:
        """Drop every CMA-ES run (e.g. after the map they search in changed). Run ids keep
        counting, so values of candidates asked before the reset are ignored."""
        self.streams.clear()
        self._leaf_stream.clear()

    def propose(self, ctx: LeafContext, n: int) -> tuple[FloatArray, list[Any]]:
        """Candidates for the selected leaf."""
        sid: int | None = None
        if self.persist:
            sid = self._leaf_stream.get(ctx.key)
            if sid is None or sid not in self.streams or self.streams[sid].cma.stopped():
                sid = self._match_or_create(ctx)
                if sid is not None:
                    self._leaf_stream[ctx.key] = sid
        if sid is None:
            mean, sigma = warm_start(ctx.X, ctx.utility, self.top_k, self.sigma_mult,
                                     self.sigma_min, self.space.sigma0)
            X = _in_region(ctx.region, self.space, n,
                           lambda m, k: mean + k * sigma * self.rng.standard_normal((m, self.space.dim)),
                           self.region_tries)
            return X, [None] * n
        X, ids = self.streams[sid].cma.ask(n)
        return X, [(sid, i) for i in ids]

    def _match_or_create(self, ctx: LeafContext) -> int | None:
        for dead in [k for k, s in self.streams.items() if s.cma.stopped()]:
            del self.streams[dead]
        if self.streams:
            sids = np.array(list(self.streams))
            anchors = np.array([self.streams[k].anchor for k in sids])
            here = np.isin(anchors, ctx.indices)
            if here.any():
                cand = sids[here]
                return int(min(cand, key=lambda k: (self.streams[int(k)].best_value, int(k))))
        if self.streams and not ctx.holds_best:
            return None
        mean, sigma = warm_start(ctx.X, ctx.utility, self.top_k, self.sigma_mult,
                                 self.sigma_min, self.space.sigma0)
        if self._next_id == 0:
            if self.first_from_prior:
                # Start where a plain CMA-ES would: the prior mean and step size.
                mean, sigma = self.space.x0, self.space.sigma0 * self.sigma_mult
            elif self.first_wide:
                # Centred on the best leaf, but as wide as the prior: a global first run.
                sigma = max(sigma, self.space.sigma0 * self.sigma_mult)
        best_local = int(np.argmax(ctx.utility))
        cma = CMAStream(mean, sigma, self.rng, self.space, popsize=self.popsize)
        sid = self._next_id
        self._next_id += 1
        anchor = int(ctx.indices[best_local])
        self.streams[sid] = _Stream(cma, anchor, float(-ctx.utility[best_local]), anchor)
        if len(self.streams) > self.max_streams:
            worst = max((k for k in self.streams if k != sid),
                        key=lambda k: (self.streams[k].best_value, k))
            del self.streams[worst]
        return sid

    def observe(self, tokens: list[Any], values: FloatArray, indices: NDArray[np.intp]) -> None:
        """Tell each stream its candidates' values."""
        for tok, v, idx in zip(tokens, values, indices, strict=True):
            if tok is None:
                continue
            sid, cid = tok
            s = self.streams.get(sid)
            if s is None:
                continue
            s.cma.tell([cid], np.array([v]))
            if v < s.best_value:
                s.best_value, s.best_idx = float(v), int(idx)


class UniformSampler:
    """Uniform (or scrambled Sobol) samples in the leaf.

    With a region test: rejection sampling inside the bounding box of the leaf's samples.
    Without one: uniform in that bounding box (the region's samples span it).
    """

    def __init__(self, space: Space, rng: np.random.Generator, sobol: bool = True,
                 region_tries: int = 8) -> None:
        self.space = space
        self.rng = rng
        self.sobol = sobol
        self.region_tries = region_tries

    def on_rebuild(self) -> None:
        """Nothing to do."""

    def propose(self, ctx: LeafContext, n: int) -> tuple[FloatArray, list[Any]]:
        """Uniform candidates in the leaf's bounding box (rejection-sampled into the region)."""
        lo = ctx.X.min(axis=0)
        hi = ctx.X.max(axis=0)
        width = np.maximum(hi - lo, 1e-9 * (1 + np.abs(lo)))
        d = self.space.dim

        def draw(m: int, shrink: float) -> FloatArray:
            if self.sobol:
                eng = qmc.Sobol(d, scramble=True, seed=self.rng)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # balance warning for m != 2^k
                    u = eng.random(m)
            else:
                u = self.rng.random((m, d))
            return lo + (0.5 - 0.5 * shrink) * width + u * (shrink * width)

        return _in_region(ctx.region, self.space, n, draw, self.region_tries), [None] * n

    def observe(self, tokens: list[Any], values: FloatArray, indices: NDArray[np.intp]) -> None:
        """Uniform sampling keeps no state."""
