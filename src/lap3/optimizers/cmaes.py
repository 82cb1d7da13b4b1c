"""CMA-ES baseline (appendix G), on pycma through :class:`lap3.samplers.cma_stream.CMAStream`.

The first run starts at the space's ``x0`` with step size ``sigma`` (appendix G tunes it in
{1, 2, 4, 8}, as for CEM). With ``restarts=True``, a run that pycma reports as stopped is replaced
by a fresh one from a uniform (box) or prior (unbounded) random point with twice the population
(IPOP-CMA-ES; Auger & Hansen 2005). The doubling stops after ``MAX_DOUBLINGS`` restarts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lap3._checks import check_config_fields
from lap3.base import IntArray, Optimizer
from lap3.samplers.cma_stream import CMAStream
from lap3.samplers.cmaes import batch_popsize
from lap3.space import FloatArray

MAX_DOUBLINGS = 10
"""Restarts after this many keep the population of the last doubling."""

_Id = tuple[int, int]  # CMAStream's (generation, member)


@dataclass(frozen=True)
class CMAESConfig:
    """Options of :class:`CMAES`.

    Attributes:
        sigma: Initial step size; None uses the space's ``sigma0``.
        popsize: Population size of the first run; None: the multiple of the first ask's size
            nearest pycma's 4 + 3 ln D (:func:`lap3.samplers.cmaes.batch_popsize`), so that no
            batch straddles two generations.
        restarts: Restart a stopped run from a random point with double the population (IPOP).
    """

    sigma: float | None = None
    popsize: int | None = None
    restarts: bool = False

    def __post_init__(self) -> None:
        check_config_fields(self)  # types; numpy scalars -> Python
        if self.sigma is not None and not (np.isfinite(self.sigma) and self.sigma > 0):
            raise ValueError(f"sigma: expected a positive number or None, got {self.sigma!r}")
        if self.popsize is not None and (
            isinstance(self.popsize, bool) or not isinstance(self.popsize, int | np.integer)
            or self.popsize < 2
        ):
            raise ValueError(f"popsize: expected an integer >= 2 or None, got {self.popsize!r}")
        if not isinstance(self.restarts, bool | np.bool_):
            raise ValueError(f"restarts: expected a bool, got {self.restarts!r}")


class CMAES(Optimizer):
    """CMA-ES (pycma) with optional IPOP restarts; candidates in any batch size.

    Random streams: ``child_rng(1)`` draws restart points, ``child_rng(2 + k)`` drives run k.
    A generation is told to pycma once all its members are known, with values made rank-safe
    over the whole store at that moment (NaN/inf rank worst). Told points that were never asked,
    or that belong to a run replaced by a restart, are stored but not told to pycma.
    """

    name = "cmaes"
    Config = CMAESConfig
    config: CMAESConfig

    def _setup(self) -> None:
        self._sigma0 = self.space.sigma0 if self.config.sigma is None else float(self.config.sigma)
        self._x0_rng = self.child_rng(1)
        self.n_restarts = 0
        self.stream = self._make_stream(self.space.x0, self.config.popsize)
        self._base_popsize = self.stream.popsize
        self._fitted = self.config.popsize is not None  # population fitted to the batch yet
        self._stopped = False
        self._ticket: dict[int, tuple[int, _Id]] = {}
        self._gens: dict[tuple[int, int], dict[int, int]] = {}  # (run, gen) -> member -> row

    def _make_stream(self, x0: FloatArray, popsize: int | None) -> CMAStream:
        rng = self.child_rng(2 + self.n_restarts)
        return CMAStream(x0, self._sigma0, rng, self.space, popsize=popsize)

    @property
    def batch_hint(self) -> int:
        """The current run's population size."""
        return self.stream.popsize

    def _restart(self) -> None:
        self.n_restarts += 1
        x0 = self.space.sample_uniform(self._x0_rng, 1)[0]
        popsize = self._base_popsize * 2 ** min(self.n_restarts, MAX_DOUBLINGS)
        self.stream = self._make_stream(x0, popsize)
        self._stopped = False
        self._gens.clear()  # partial generations of the replaced run

    def _ask(self, n: int, tickets: IntArray) -> FloatArray:
        if not self._fitted:  # the first ask sets the population (the run has drawn nothing)
            self._fitted = True
            popsize = batch_popsize(self.space.dim, n)
            if popsize != self.stream.popsize:
                self.stream = self._make_stream(self.space.x0, popsize)
                self._base_popsize = popsize
        if self._stopped and self.config.restarts:
            self._restart()
        X, ids = self.stream.ask(n)
        for t, cid in zip(tickets, ids, strict=True):
            self._ticket[int(t)] = (self.n_restarts, cid)
        return self.space.clip(X)

    def _tell(self, X: FloatArray, values: FloatArray, features: FloatArray | None,
              tickets: IntArray, indices: IntArray) -> None:
        full: list[int] = []
        for t, idx in zip(tickets, indices, strict=True):
            entry = self._ticket.pop(int(t), None)
            if entry is None:
                continue  # not asked (ticket -1)
            run, (g, j) = entry
            if run != self.n_restarts:
                continue  # belongs to a run that was replaced
            members = self._gens.setdefault((run, g), {})
            members[j] = int(idx)
            if len(members) == self.stream.popsize:
                full.append(g)
        if not full:
            return
        clean = self.store.clean_values()
        for g in full:
            members = self._gens.pop((self.n_restarts, g))
            ids = [(g, j) for j in sorted(members)]
            rows = np.array([members[j] for j in sorted(members)], dtype=np.intp)
            self.stream.tell(ids, clean[rows])
        if self.config.restarts:
            self._stopped = self.stream.stopped()
