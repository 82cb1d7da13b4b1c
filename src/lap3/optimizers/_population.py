"""The generation bookkeeping shared by CEM, iCEM and MPPI.

A generation of candidates is sampled at once and handed out in any batch size; a fresh one is
sampled when the previous one has been fully handed out. A generation is passed to
:meth:`PopulationOptimizer._update` as soon as all of its members are told (generations may
complete in any order). Told points that were never asked are stored but do not enter an update.
"""

from __future__ import annotations

from abc import abstractmethod
from collections import deque
from typing import Any

import numpy as np

from lap3.base import IntArray, Optimizer
from lap3.space import FloatArray


class PopulationOptimizer(Optimizer):
    """Base of the population methods: subclasses define :meth:`_sample` and :meth:`_update`
    (and may size generations by :meth:`_generation_size`); their config has ``popsize``.

    Attributes:
        n_generations: Generations used for an update so far.
    """

    def _setup(self) -> None:
        self.n_generations = 0
        self._queue: deque[tuple[int, int]] = deque()
        self._gens: dict[int, dict[str, Any]] = {}
        self._ticket: dict[int, tuple[int, int]] = {}
        self._next_gen = 0

    @property
    def batch_hint(self) -> int:
        """One generation: ``popsize``."""
        return int(self.config.popsize)

    def _generation_size(self, generation: int) -> int:
        """Members of generation number ``generation`` (default: ``popsize``)."""
        return int(self.config.popsize)

    @abstractmethod
    def _sample(self, n: int) -> FloatArray:
        """``n`` new candidates, shape (n, D), before clipping into the box."""

    @abstractmethod
    def _update(self, gen: dict[str, Any]) -> None:
        """Update the search distribution from a fully told generation (``gen["idx"]``: the
        store rows of its members)."""

    def _new_generation(self) -> None:
        N = self._generation_size(self._next_gen)
        X = self.space.clip(self._sample(N))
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
            self.n_generations += 1
