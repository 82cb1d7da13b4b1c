"""Cross-entropy method (CEM, appendix G): a diagonal Gaussian refitted to the elites.

Each generation draws ``popsize`` (N) candidates from N(mean, diag(std^2)), clipped into the box
when the space is bounded. When all N are told, the mean (and, by default, the per-coordinate
std) is refitted on the best ``elite_frac * N`` (N_e = N/10 in the appendix) members. The initial
mean is the space's ``x0`` and the initial std is ``sigma`` (appendix G tunes it in {1, 2, 4, 8}).

The appendix text keeps σ fixed and only moves the mean; ``fit_std=False`` gives that variant.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from lap3.base import IntArray, Optimizer, register
from lap3.space import FloatArray


@dataclass(frozen=True)
class CEMConfig:
    """Options of :class:`CEM`.

    Attributes:
        popsize: Population size N per generation.
        elite_frac: Fraction of each generation kept as elites (N_e = round(elite_frac * N),
            at least 1).
        sigma: Initial standard deviation; None uses the space's ``sigma0``.
        alpha: Smoothing: new = alpha * old + (1 - alpha) * elite estimate (0: no smoothing).
        min_std: Floor on every coordinate's std, so the search never collapses to a point.
        fit_std: Refit the per-coordinate std on the elites (False: keep ``sigma`` fixed).
    """

    popsize: int = 100
    elite_frac: float = 0.1
    sigma: float | None = None
    alpha: float = 0.0
    min_std: float = 1e-6
    fit_std: bool = True

    def __post_init__(self) -> None:
        if (isinstance(self.popsize, bool) or not isinstance(self.popsize, int | np.integer)
                or self.popsize < 2):
            raise ValueError(f"popsize: expected an integer >= 2, got {self.popsize!r}")
        if not 0.0 < float(self.elite_frac) <= 1.0:
            raise ValueError(f"elite_frac: expected a number in (0, 1], got {self.elite_frac!r}")
        if self.sigma is not None and not (np.isfinite(self.sigma) and self.sigma > 0):
            raise ValueError(f"sigma: expected a positive number or None, got {self.sigma!r}")
        if not 0.0 <= float(self.alpha) < 1.0:
            raise ValueError(f"alpha: expected a number in [0, 1), got {self.alpha!r}")
        if not (np.isfinite(self.min_std) and self.min_std >= 0):
            raise ValueError(f"min_std: expected a finite number >= 0, got {self.min_std!r}")

    @property
    def n_elite(self) -> int:
        """Number of elites per generation."""
        return max(1, min(self.popsize, round(self.elite_frac * self.popsize)))


@register
class CEM(Optimizer):
    """Cross-entropy method with a diagonal Gaussian (appendix G baseline).

    Candidates are handed out from the current generation in any batch size; a fresh
    generation is sampled when the previous one has been fully handed out. A generation updates
    the distribution as soon as all of its members are told (generations may complete in any
    order). Told points that were never asked are stored but do not enter the update.
    """

    name = "cem"
    Config = CEMConfig
    config: CEMConfig

    def _setup(self) -> None:
        sigma = self.space.sigma0 if self.config.sigma is None else float(self.config.sigma)
        self.mean: FloatArray = self.space.x0.astype(float).copy()
        self.std: FloatArray = np.full(self.dim, sigma)
        self.n_generations = 0  # generations used for an update
        self._queue: deque[tuple[int, int]] = deque()
        self._gens: dict[int, dict[str, Any]] = {}
        self._ticket: dict[int, tuple[int, int]] = {}
        self._next_gen = 0

    @property
    def batch_hint(self) -> int:
        """One generation: ``popsize``."""
        return self.config.popsize

    def _new_generation(self) -> None:
        N = self.config.popsize
        X = self.mean + self.std * self.rng.standard_normal((N, self.dim))
        X = self.space.clip(X)
        g = self._next_gen
        self._next_gen += 1
        self._gens[g] = {"X": X, "idx": np.full(N, -1, dtype=np.intp), "left": N}
        self._queue.extend((g, j) for j in range(N))

    def _ask(self, n: int, tickets: IntArray) -> FloatArray:
        out = np.empty((n, self.dim))
        for i, t in enumerate(tickets):
            if not self._queue:
                self._new_generation()
            g, j = self._queue.popleft()
            out[i] = self._gens[g]["X"][j]
            self._ticket[int(t)] = (g, j)
        return out

    def _tell(self, X: FloatArray, values: FloatArray, features: FloatArray | None,
              tickets: IntArray, indices: IntArray) -> None:
        done: list[int] = []
        for t, idx in zip(tickets, indices, strict=True):
            gj = self._ticket.pop(int(t), None)
            if gj is None:
                continue  # not asked (ticket -1): stored only
            g, j = gj
            gen = self._gens[g]
            gen["idx"][j] = idx
            gen["left"] -= 1
            if gen["left"] == 0:
                done.append(g)
        for g in done:
            self._update(self._gens.pop(g))

    def _update(self, gen: dict[str, Any]) -> None:
        idx: IntArray = gen["idx"]
        # Rank-safe values of the whole store at update time, so NaN/inf told in an earlier
        # batch of this generation still rank worst against values told later.
        vals = self.store.clean_values()[idx]
        order = np.argsort(vals, kind="stable")[: self.config.n_elite]
        elites = self.store.X[idx[order]]
        a = float(self.config.alpha)
        self.mean = a * self.mean + (1.0 - a) * elites.mean(axis=0)
        if self.config.fit_std:
            std = elites.std(axis=0) if len(elites) > 1 else self.std
            self.std = np.maximum(a * self.std + (1.0 - a) * std, self.config.min_std)
        self.n_generations += 1
