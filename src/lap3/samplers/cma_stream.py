"""One CMA-ES run asked and told in any batch sizes (pycma underneath), LaP3's persistent inner
run and its polish run (docs/algorithm.md §6).

pycma updates its distribution once per generation of ``popsize`` samples. The wrapper hands out
candidates one batch at a time (any size), collects their values in any order, and tells pycma a
generation as soon as all of its members are known. Randomness comes from a
``numpy.random.Generator`` passed in (pycma's ``randn`` option), never from numpy's global RNG.
"""

from __future__ import annotations

import warnings
from collections import deque
from typing import Any

import cma
import numpy as np
from numpy.typing import NDArray

from lap3.space import FloatArray, Space

BOUNDARIES = ("transform", "resample")
"""How a persistent CMA-ES run keeps to a box (:class:`CMAStream`'s ``boundary``)."""
RESAMPLE_TRIES = 100
"""``boundary="resample"``: new draws for a candidate outside the box before it is clipped."""


class CMAStream:
    """One CMA-ES run whose candidates are asked and told in arbitrary batch sizes.

    Args:
        x0: Initial mean, shape (D,).
        sigma0: Initial step size.
        rng: Random generator used for all of pycma's normal samples.
        space: Search space (a box is kept as ``boundary`` says).
        popsize: Population size (None: pycma's default 4 + 3 ln D).
        options: Extra pycma options.
        boundary: How a box is kept (:data:`BOUNDARIES`): ``"transform"``, pycma's ``bounds``
            (its BoundTransform maps every candidate into the box), or ``"resample"``: pycma
            runs unbounded and a candidate outside the box is replaced by a new draw of the
            same generation, up to :data:`RESAMPLE_TRIES` times, then clipped (as the
            ``cmaes`` package that optuna uses). Under the transform the mean can drift past a
            face, where the function is flat along that coordinate and the step size stops
            shrinking: on BBOB's Weierstrass (f16) at D = 40 single runs from the centre ended
            at a geometric mean regret of 36 with it and 2.6 with resampling (docs/algorithm.md
            §6).
    """

    def __init__(
        self,
        x0: FloatArray,
        sigma0: float,
        rng: np.random.Generator,
        space: Space,
        popsize: int | None = None,
        options: dict[str, Any] | None = None,
        boundary: str = "transform",
    ) -> None:
        if boundary not in BOUNDARIES:
            raise ValueError(f"boundary: expected one of {', '.join(map(repr, BOUNDARIES))}, "
                             f"got {boundary!r}")
        self._rng = rng
        self.space = space
        opts: dict[str, Any] = {
            "randn": self._randn,
            "seed": np.nan,
            "verbose": -9,
            "verb_disp": 0,
            "verb_log": 0,
            "tolfun": 0.0,
            "tolfunhist": 0.0,
            "tolflatfitness": 1e9,
            "tolstagnation": int(1e9),
            # pycma switches to TPA step-size adaptation at high dimension, which needs each
            # generation told before the next is asked; CSA allows generations in flight.
            "AdaptSigma": cma.sigma_adaptation.CMAAdaptSigmaCSA,
        }
        self._maxstd: float | None = None
        lo, hi = space.lower, space.upper
        self._resample = lo is not None and hi is not None and boundary == "resample"
        if lo is not None and hi is not None and not self._resample:
            opts["bounds"] = [lo.tolist(), hi.tolist()]
            if space.dim == 1:
                # pycma caps each std at a third of the bound range by rescaling a diagonal
                # that does not exist in 1-D ("not yet initialized (dimension needed)"); the
                # same cap is applied to sigma after each tell instead.
                opts["maxstd"] = np.inf
                self._maxstd = float(hi[0] - lo[0]) / 3.0
        if popsize is not None:
            opts["popsize"] = int(popsize)
        if options:
            opts.update(options)
            if "maxstd" in options:
                self._maxstd = None
        x0 = np.asarray(x0, dtype=float)
        if space.lower is not None and space.upper is not None:
            # pycma rejects an initial mean on the boundary; keep it strictly inside.
            eps = 1e-9 * (space.upper - space.lower)
            x0 = np.clip(x0, space.lower + eps, space.upper - eps)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.es = cma.CMAEvolutionStrategy(x0, float(sigma0), opts)
        self.popsize = int(self.es.popsize)
        self._queue: deque[tuple[int, int]] = deque()
        self._gens: dict[int, dict[str, Any]] = {}
        self._next_gen = 0
        self.n_generations = 0
        self.best_value = float("inf")

    def _randn(self, *shape: int) -> FloatArray:
        return self._rng.standard_normal(shape)

    @property
    def sigma(self) -> float:
        """Current overall step size."""
        return float(self.es.sigma)

    @property
    def mean(self) -> FloatArray:
        """Current distribution mean."""
        return np.asarray(self.es.mean, dtype=float).copy()

    def stopped(self) -> bool:
        """Whether pycma reports a termination condition (e.g. step size collapsed)."""
        if self.sigma < 1e-12:
            return True
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return bool(self.es.stop())

    def ask(self, n: int) -> tuple[FloatArray, list[tuple[int, int]]]:
        """``n`` candidates and their ids (generation, member)."""
        out: list[FloatArray] = []
        ids: list[tuple[int, int]] = []
        while len(out) < n:
            if not self._queue:
                self._new_generation()
            g, j = self._queue.popleft()
            out.append(self._gens[g]["X"][j])
            ids.append((g, j))
        return np.array(out), ids

    def _new_generation(self) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sols = self.es.ask()
            if self._resample:
                sols = self._redraw_outside(sols)
        X = np.array(sols, dtype=float)
        if self._resample:
            X = self.space.clip(X)  # after RESAMPLE_TRIES draws outside: the nearest point
        g = self._next_gen
        self._next_gen += 1
        self._gens[g] = {"X": X, "raw": sols, "vals": np.full(len(X), np.nan), "left": len(X)}
        self._queue.extend((g, j) for j in range(len(X)))

    def _redraw_outside(self, sols: list[FloatArray]) -> list[FloatArray]:
        """``sols`` with each candidate outside the box replaced by the next draw inside it, in
        order, at most :data:`RESAMPLE_TRIES` draws per candidate. The draws come from pycma in
        blocks (one ``ask`` per block, not per draw), and the random stream is then set to
        where one draw at a time would have left it, so the result is the one-at-a-time one."""
        assert self.space.lower is not None and self.space.upper is not None
        lo, hi = self.space.lower, self.space.upper

        def inside_box(A: FloatArray) -> NDArray[np.bool_]:
            return np.all((A >= lo) & (A <= hi), axis=1)

        X = np.asarray(sols, dtype=float)
        bad = np.flatnonzero(~inside_box(X))
        if not bad.size:
            return sols
        state = self._rng.bit_generator.state
        draws = np.empty((0, X.shape[1]))
        inside = np.empty(0, dtype=bool)
        k = 0  # draws used so far
        for j in bad:
            stop = k + RESAMPLE_TRIES  # this candidate's last draw, exclusive
            while True:
                hit = np.flatnonzero(inside[k:stop])
                if hit.size or len(draws) >= stop:
                    break
                more = np.asarray(self.es.ask(max(len(draws), 2 * bad.size)), dtype=float)
                draws = np.concatenate([draws, more])
                inside = np.concatenate([inside, inside_box(more)])
            k = k + int(hit[0]) + 1 if hit.size else stop
            X[j] = draws[k - 1]
        self._rng.bit_generator.state = state
        self._rng.standard_normal((k, X.shape[1]))  # the k draws one at a time would have used
        return list(X)

    def tell(self, ids: list[tuple[int, int]], values: FloatArray) -> None:
        """Record values (finite, minimised) for candidates previously asked."""
        for (g, j), val in zip(ids, values, strict=True):
            gen = self._gens.get(g)
            if gen is None or not np.isnan(gen["vals"][j]):
                continue  # unknown or already told: ignore duplicates
            gen["vals"][j] = float(val)
            gen["left"] -= 1
            self.best_value = min(self.best_value, float(val))
            if gen["left"] == 0:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    if getattr(self.es, "_flgtelldone", False):
                        # Several generations were in flight and one was told already:
                        # pycma insists on ask/tell alternation, so re-open the iteration.
                        self.es.ask()
                    self.es.tell(gen["raw"], gen["vals"].tolist())
                if self._maxstd is not None:
                    std = float(self.es.stds[0])
                    if std > self._maxstd:
                        self.es.sigma *= self._maxstd / std
                self.n_generations += 1
                del self._gens[g]
