"""CMA-ES as LaP3's inner sampler: warm-started runs inside the selected leaf, each a
:class:`lap3.samplers.cma_stream.CMAStream` (pycma asked and told in any batch sizes).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lap3._numerics import mean_std
from lap3.samplers.base import LeafContext, _in_region
from lap3.samplers.cma_stream import CMAStream
from lap3.samplers.noise import sequence_noise
from lap3.space import FloatArray, Space


def batch_popsize(dim: int, batch: int, popsize: int | None = None) -> int:
    """The population of a CMA-ES asked ``batch`` candidates at a time: ``popsize`` if given,
    else the multiple of ``batch`` nearest pycma's default 4 + floor(3 ln D) (at least ``batch``).

    With a population that is not a multiple of the batch, a batch straddles two generations:
    the next generation is sampled before the current one is told, from the old mean and step
    size, so every update acts on stale samples. lap3 therefore fits the population to the batch
    (as nevergrad sizes it by its workers). On osimertinib MPO in the molecule VAE's latent
    (D = 32, 20 per ask, seeds 100-105) the default 14 gave 0.789 and 20 gave 0.814
    (docs/protocol.md §2).
    """
    if popsize is not None:
        return int(popsize)
    default = 4 + int(3 * np.log(max(1, int(dim))))
    b = max(1, int(batch))
    return b * max(1, int(round(default / b)))


STALL_PER_DIM = 10
"""The default retirement streak, per dimension: a run 10 D candidates without improvement
retires (100 at D = 10, as chosen on BBOB; at D = 100 a fixed 100 retired runs still
converging on Ackley, docs/algorithm.md §10)."""


def resolve_stall(stall: int | None, dim: int) -> int:
    """``stall``, or :data:`STALL_PER_DIM` x ``dim`` when it is None."""
    return STALL_PER_DIM * int(dim) if stall is None else int(stall)


WARM_STARTS = ("recombine", "cma", "diagonal")
"""Warm-start rules of a fresh CMA-ES in a leaf (see :func:`warm_start`)."""
DIAGONAL_FLOOR = 1e-3
"""``rule="diagonal"``: no coordinate's step falls below this fraction of the mean spread, so
a coordinate on which the leaf's best agree still moves a little (CEM's ``min_std``)."""


def _cma_told(top: FloatArray, sigma0: float) -> tuple[FloatArray, float]:
    """Mean and step size of a CMA-ES started at the mean m0 of ``top`` (k samples, best
    first) with step ``sigma0`` after one generation made of ``top``: the authors' warm start
    (they tell pycma 3.0.3 the leaf's best samples). Written out (Hansen's CMA-ES tutorial, as
    pycma 3.0.3 computes it with C = I):

    * recombination: mu = k // 2, w_i = ln((k+1)/2) - ln i normalised, m1 = sum_i w_i x_i;
    * cumulative step-size adaptation from p_sigma = 0: mu_eff = 1 / sum w_i^2,
      c_s = (mu_eff + 2) / (D + mu_eff + 3), d_s = 1 + 2 max(0, sqrt((mu_eff-1)/(D+1)) - 1) + c_s,
      p = sqrt(c_s (2 - c_s) mu_eff) (m1 - m0) / sigma0,
      sigma1 = sigma0 exp(clip((c_s / d_s) (|p| / chi_D - 1), -1, 1)),
      chi_D = sqrt(D) (1 - 1/(4D) + 1/(21 D^2)).

    Matches pycma 3.0.3 to about 1e-7 in sigma1 from D = 5 on (0.98550 for 20 samples in 432
    dimensions). pycma >= 4 adapts the step by two-point adaptation there instead, so the
    formula is kept here rather than calling the installed pycma.
    """
    k, dim = top.shape
    mu = k // 2
    w = np.log((k + 1) / 2.0) - np.log(np.arange(1, mu + 1))
    w /= w.sum()
    m1 = w @ top[:mu]
    m0 = top.mean(axis=0)
    mueff = 1.0 / float(w @ w)
    cs = (mueff + 2.0) / (dim + mueff + 3.0)
    ds = 1.0 + 2.0 * max(0.0, np.sqrt((mueff - 1.0) / (dim + 1.0)) - 1.0) + cs
    p = np.sqrt(cs * (2.0 - cs) * mueff) * (m1 - m0) / sigma0
    chi = np.sqrt(dim) * (1.0 - 1.0 / (4.0 * dim) + 1.0 / (21.0 * dim * dim))
    step = (cs / ds) * (float(np.linalg.norm(p)) / chi - 1.0)
    return m1, float(sigma0 * np.exp(min(1.0, max(-1.0, step))))


def warm_start(X: FloatArray, utility: FloatArray, top_k: int, sigma_mult: float,
               sigma_min: float, fallback_sigma: float,
               rule: str = "recombine") -> tuple[FloatArray, float | FloatArray]:
    """Mean and step size from the leaf's best samples (docs/algorithm.md §6).

    sigma0 = max(sigma_min, mean per-coordinate std of the best <= ``top_k`` samples) *
    sigma_mult, as the authors. ``rule="recombine"``: mean = the log-weighted recombination
    of all of them, step sigma0. ``rule="cma"`` (the authors' code): a CMA-ES started at their
    mean with sigma0 and population k is told them as one generation (:func:`_cma_told`): the
    mean is the weighted mean of the best k // 2 and the step size sigma0 after one step-size
    adaptation (0.9855 sigma0 for 20 samples in 432 dimensions). The first covariance update
    (weight ~1e-4 there) is left out: candidates are N(mean, step^2 I). ``rule="diagonal"``
    (lap3, CEM's elite fit inside the leaf): the recombination's mean, and per coordinate i the
    step max(sigma_min, std_i, DIAGONAL_FLOOR * spread) * sigma_mult (a vector), so candidates
    are N(mean, diag(step^2)).
    """
    order = np.argsort(-utility, kind="stable")[: max(1, top_k)]
    top = X[order]
    k = top.shape[0]
    std = mean_std(top)[1] if k >= 2 else np.zeros(top.shape[1])  # no overflow near 1e308
    spread = float(std.mean())
    if spread <= 0:
        spread = fallback_sigma
    sigma0 = max(sigma_min, spread) * sigma_mult
    if rule == "cma" and k >= 2:
        return _cma_told(top, sigma0)
    if rule not in WARM_STARTS:
        raise ValueError(f"warm_start: expected one of {', '.join(map(repr, WARM_STARTS))}, got {rule!r}")
    w = np.log(k + 0.5) - np.log(np.arange(1, k + 1))
    w /= w.sum()
    if rule == "diagonal" and k >= 2:
        per = np.maximum(std, DIAGONAL_FLOOR * spread)
        return w @ top, np.maximum(sigma_min, per) * sigma_mult
    return w @ top, sigma0


RESTARTS = ("leaf", "wide", "prior")
"""How a persistent run starts when no earlier run is alive (:class:`CMAESSampler`'s ``restart``)."""


@dataclass
class _Stream:
    cma: CMAStream
    best_idx: int
    best_value: float
    anchor: int
    told: int = 0  # candidates of this run told so far
    improved_at: int = 0  # ``told`` when the run last improved its best value


class CMAESSampler:
    """CMA-ES inside the leaf, warm-started from the leaf's best samples.

    Two modes:

    - ``persist=False`` (the authors' LaP3 and LaMCTS): every selection starts a fresh CMA-ES
      from :func:`warm_start` and takes its first candidates. A fresh CMA-ES's first generation
      is exactly N(mean, sigma0^2 I), so it is drawn directly instead of constructing a
      D-dimensional pycma object per sample (docs/pitfalls.md §7). With a region test the draws are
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
        popsize: CMA-ES population of a persistent run (None: the multiple of the ask's size
            nearest 4 + 3 ln D, :func:`batch_popsize`).
        top_k: Samples used for the warm start (authors: 20).
        sigma_mult: Multiplier of the warm-start step size.
        sigma_min: Floor of the warm-start step size (authors: 1 for their unbounded tasks).
        persist: See above.
        max_streams: Most CMA-ES runs kept alive at once (worst dropped first).
        region_tries: Rejection rounds before giving up on the region.
        first_from_prior: Start the first persistent run at the space's x0 with its sigma0
            (where a plain CMA-ES starts) instead of from the leaf's best samples.
        first_wide: Give the first run at least the prior's step size.
        warm_start: The warm-start rule, ``"recombine"`` or ``"cma"`` (:func:`warm_start`).
        stall: Retire a persistent run once this many of its candidates in a row have not
            improved its best value (0: never). The next visit to a leaf then starts a new run
            there: a restart placed by the tree (docs/algorithm.md §6).
        restart: How a run starts when every earlier run has stopped or been retired:
            ``"leaf"`` (the leaf's warm start, as any other new run),
            ``"wide"`` (the warm start's mean with the prior's step size sigma0, a global
            restart centred by the tree) or ``"prior"`` (the space's x0 and sigma0, a plain
            CMA-ES restart).
        elitist: Persistent runs use pycma's plus-selection (``CMA_elitist``).
        noise_beta: Colour of the warm-start Gaussian's draws along the time axis of a
            (``horizon``, D / ``horizon``) sequence (:func:`lap3.samplers.noise.sequence_noise`;
            0: white). Persistent pycma runs draw white noise whatever it is.
        horizon: Time steps of the flattened sequence (None: every coordinate is a step).
        suffix: Probability that a warm-start draw is a continuation of the leaf's best sample
            instead: it keeps that sample's first t steps, t uniform in 1 .. ``horizon`` - 1,
            and the Gaussian draw's steps from t on (:meth:`continue_best`). Persistent
            pycma runs' candidates are never changed.
        boundary: How persistent runs keep to a box (:class:`CMAStream`).
    """

    def __init__(self, space: Space, rng: np.random.Generator, popsize: int | None = None,
                 top_k: int = 20, sigma_mult: float = 1.0, sigma_min: float = 0.0,
                 persist: bool = True, max_streams: int = 8, region_tries: int = 8,
                 first_from_prior: bool = False, first_wide: bool = False,
                 warm_start: str = "recombine", stall: int = 0, restart: str = "leaf",
                 elitist: bool = False, noise_beta: float = 0.0, horizon: int | None = None,
                 suffix: float = 0.0, boundary: str = "transform") -> None:
        self.space = space
        self.boundary = boundary
        self.suffix = float(suffix)
        self.noise_beta = float(noise_beta)
        self.horizon = horizon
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
        if warm_start not in WARM_STARTS:
            raise ValueError(f"warm_start: expected one of {', '.join(map(repr, WARM_STARTS))}, "
                             f"got {warm_start!r}")
        self.warm_start = warm_start
        if restart not in RESTARTS:
            raise ValueError(f"restart: expected one of {', '.join(map(repr, RESTARTS))}, "
                             f"got {restart!r}")
        self.stall = int(stall)
        self.restart = restart
        self.elitist = bool(elitist)
        self.n_retired = 0  # runs retired for stalling
        self.n_ended = 0  # runs retired or stopped by pycma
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
            if sid is None or sid not in self.streams or self._done(self.streams[sid]):
                sid = self._match_or_create(ctx, n)
                if sid is not None:
                    self._leaf_stream[ctx.key] = sid
        if sid is None:
            mean, sigma = warm_start(ctx.X, ctx.utility, self.top_k, self.sigma_mult,
                                     self.sigma_min, self.space.sigma0, self.warm_start)
            best = ctx.X[int(np.argmax(ctx.utility))]
            X = _in_region(ctx.region, self.space, n,
                           lambda m, k: self.continue_best(best, mean + k * sigma * sequence_noise(
                               self.rng, self.noise_beta, m, self.space.dim, self.horizon)),
                           self.region_tries)
            return X, [None] * n
        X, ids = self.streams[sid].cma.ask(n)
        return X, [(sid, i) for i in ids]

    def continue_best(self, best: FloatArray, X: FloatArray) -> FloatArray:
        """``X`` with each row, with probability ``suffix``, made a continuation of ``best``:
        its first t steps (of ``horizon``, t uniform in 1 .. horizon - 1) are ``best``'s. In
        time-ordered coordinates where a step's action depends only on the coordinates up to its
        own step (the planners' AR(1) coordinates, :mod:`lap3.planning.action_noise`) the rollout
        follows the best one's for t steps and explores from where it had got to: the
        continuous counterpart of the categorical sampler's continuations (docs/algorithm.md §6).
        """
        steps = self.horizon or self.space.dim
        if self.suffix <= 0 or steps < 2:
            return X
        per = self.space.dim // steps
        chosen = np.flatnonzero(self.rng.random(len(X)) < self.suffix)
        cuts = self.rng.integers(1, steps, size=len(chosen)) * per
        for i, c in zip(chosen, cuts, strict=True):
            X[i, :c] = best[:c]
        return X

    def _stalled(self, s: _Stream) -> bool:
        return self.stall > 0 and s.told - s.improved_at >= self.stall

    def _done(self, s: _Stream) -> bool:
        return s.cma.stopped() or self._stalled(s)

    def _match_or_create(self, ctx: LeafContext, n: int) -> int | None:
        for dead in [k for k, s in self.streams.items() if self._done(s)]:
            self.n_retired += not self.streams[dead].cma.stopped()
            self.n_ended += 1
            del self.streams[dead]
        if self.streams:
            sids = np.array(list(self.streams))
            anchors = np.array([self.streams[k].anchor for k in sids])
            here = np.isin(anchors, ctx.indices)
            if here.any():
                cand = sids[here]
                return int(min(cand, key=lambda k: (self.streams[int(k)].best_value, int(k))))
            if not ctx.holds_best:
                return None
            # The leaf holds the best value. If a run has reached that value already, it goes
            # on: many samples can share the best value (latents that decode to one molecule)
            # and the tree spreads them over leaves, so matching by anchor alone would start a
            # new run at every visit. A new run starts only at a new record.
            owner = min(self.streams, key=lambda k: (self.streams[k].best_value, k))
            if self.streams[owner].best_value <= -float(np.max(ctx.utility)):
                return owner
        if ctx.partial:
            return None  # the rest of the batch is initial design: start the run at a full batch
        mean, sigma = warm_start(ctx.X, ctx.utility, self.top_k, self.sigma_mult,
                                 self.sigma_min, self.space.sigma0, self.warm_start)
        if self._next_id > 0 and not self.streams and self.restart != "leaf":
            # a restart: every earlier run has stopped or been retired
            sigma = self.space.sigma0 * self.sigma_mult
            if self.restart == "prior":
                mean = self.space.x0
        elif self._next_id == 0:
            if self.first_from_prior:
                # Start where a plain CMA-ES would: the prior mean and step size.
                mean, sigma = self.space.x0, self.space.sigma0 * self.sigma_mult
            elif self.first_wide:
                # Centred on the best leaf, but as wide as the prior: a global first run.
                sigma = np.maximum(sigma, self.space.sigma0 * self.sigma_mult)
        best_local = int(np.argmax(ctx.utility))
        # a persistent run starts isotropic (a diagonal warm start's mean step)
        popsize = batch_popsize(self.space.dim, n, self.popsize)  # no batch over two generations
        cma = CMAStream(mean, float(np.mean(sigma)), self.rng, self.space, popsize=popsize,
                        options={"CMA_elitist": True} if self.elitist else None,
                        boundary=self.boundary)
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
            s.told += 1
            if v < s.best_value:
                s.best_value, s.best_idx, s.improved_at = float(v), int(idx), s.told
