"""Voronoi optimistic optimisation (VOO; Kim et al., AAAI 2020), the VOOT baseline's sampler.

Appendix G tunes VOO's ``exploration`` in {0.1, 0.3, 0.5}. With that probability a candidate is
drawn uniformly from the space (from the prior when unbounded); otherwise it is drawn from the
Voronoi cell of the best point so far, by rejection: Gaussian perturbations of the best point
with per-coordinate std ``local_sigma * width * shrink**t`` for tries t = 0, 1, ... (the authors
use width / e^(t+1)), keeping the first one whose nearest told point is the best. After
``max_tries`` failures the smallest perturbation is used.

The cell test is exact but cheap: a candidate at distance r from the best b is first compared
with b's nearest told points (which reject large steps at once), then with every told point
within 2r of b; by the triangle inequality no farther point can be closer to it than b.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.distance import cdist

from lap3._checks import check_config_fields
from lap3.base import IntArray, Optimizer
from lap3.space import FloatArray

_CHUNK = 4  # tries drawn and tested together
_NEAR = 16  # nearest neighbours of the best used for the quick rejection
_RECENT = 256  # points told since the last sort before sorting again


@dataclass(frozen=True)
class VOOConfig:
    """Options of :class:`VOO`.

    Attributes:
        exploration: Probability of a uniform (prior) sample instead of a best-cell sample.
        local_sigma: Std of the first perturbation, as a fraction of the box width (unbounded:
            of 4 * sigma0). The authors' value is 1/e.
        shrink: Factor applied to the std after each rejected try (authors: 1/e).
        max_tries: Tries per candidate before falling back to the smallest perturbation.
    """

    exploration: float = 0.3
    local_sigma: float = float(np.exp(-1.0))
    shrink: float = float(np.exp(-1.0))
    max_tries: int = 40

    def __post_init__(self) -> None:
        check_config_fields(self)  # types; numpy scalars -> Python
        if not 0.0 <= float(self.exploration) <= 1.0:
            raise ValueError(f"exploration: expected a number in [0, 1], got {self.exploration!r}")
        if not (np.isfinite(self.local_sigma) and self.local_sigma > 0):
            raise ValueError(f"local_sigma: expected a positive number, got {self.local_sigma!r}")
        if not 0.0 < float(self.shrink) < 1.0:
            raise ValueError(f"shrink: expected a number in (0, 1), got {self.shrink!r}")
        if (isinstance(self.max_tries, bool) or not isinstance(self.max_tries, int | np.integer)
                or self.max_tries < 1):
            raise ValueError(f"max_tries: expected a positive integer, got {self.max_tries!r}")


class VOO(Optimizer):
    """VOO: uniform exploration mixed with sampling in the best point's Voronoi cell.

    All told points (asked or not) define the Voronoi cells; points asked but not yet told do
    not. Every candidate of one ``ask(n)`` is drawn independently against the same told set.
    """

    name = "voo"
    Config = VOOConfig
    config: VOOConfig

    def _setup(self) -> None:
        self._best = -1  # store row the caches refer to
        self._d = np.empty(0)  # distance of each of the first _nd store rows to the best
        self._nd = 0
        self._ns = 0  # store rows [0, _ns) are also held sorted by distance:
        self._Ps = np.empty((0, self.dim))  # those points, nearest first
        self._ds = np.empty(0)  # and their distances
        self.n_local = 0  # local candidates proposed
        self.n_fallback = 0  # of which no try landed in the cell

    def _ask(self, n: int, tickets: IntArray) -> FloatArray:
        if self.store.n == 0:
            return self.space.sample_uniform(self.rng, n)
        explore = self.rng.random(n) < self.config.exploration
        out = np.empty((n, self.dim))
        out[explore] = self.space.sample_uniform(self.rng, int(explore.sum()))
        local = np.flatnonzero(~explore)
        if local.size:
            xb = self.store.X[self._refresh()]
            for i in local:
                out[i] = self._sample_cell(xb)
        return out

    def _tell(self, X: FloatArray, values: FloatArray, features: FloatArray | None,
              tickets: IntArray, indices: IntArray) -> None:
        pass  # everything needed lives in the store

    def _refresh(self) -> int:
        """Update the distance caches for the current best row (returned)."""
        n = self.store.n
        b = self.store.best_index()
        if b != self._best:
            self._best, self._nd = b, 0
        if self._d.size < n:
            grown = np.empty(max(n, 2 * self._d.size))
            grown[: self._nd] = self._d[: self._nd]
            self._d = grown
        if self._nd < n:
            new = self.store.X[self._nd : n]
            self._d[self._nd : n] = np.sqrt(((new - self.store.X[b]) ** 2).sum(axis=1))
        if self._nd == 0 or n - self._ns > _RECENT:
            order = np.argsort(self._d[:n], kind="stable")
            self._Ps, self._ds, self._ns = self.store.X[order], self._d[order], n
        self._nd = n
        return b

    def _sample_cell(self, xb: FloatArray) -> FloatArray:
        """One point of the best point's Voronoi cell by shrinking Gaussian rejection."""
        cfg = self.config
        recent = self.store.X[self._ns :]  # told since the last sort (contiguous rows)
        near = self._Ps[:_NEAR]
        std0 = cfg.local_sigma * self.space.width
        self.n_local += 1
        last = xb
        for t0 in range(0, cfg.max_tries, _CHUNK):
            c = min(_CHUNK, cfg.max_tries - t0)
            scale = cfg.shrink ** np.arange(t0, t0 + c, dtype=float)
            Z = self.rng.standard_normal((c, self.dim))
            C = self.space.clip(xb + (scale[:, None] * std0) * Z)
            last = C[-1]
            # Quick test against the best's nearest points and the unsorted recent ones.
            # near[0] is the best itself (or an identical copy), so its column is r^2.
            Dn = cdist(C, near, "sqeuclidean")
            r2 = Dn[:, 0]
            ok = Dn.min(axis=1) >= r2
            if len(recent):
                ok &= cdist(C, recent, "sqeuclidean").min(axis=1) >= r2
            for i in np.flatnonzero(ok):
                # The rest: sorted points within 2r of the best (a contiguous slice).
                m = int(np.searchsorted(self._ds, 2.0 * np.sqrt(r2[i]) * (1.0 + 1e-9), "right"))
                rest = self._Ps[_NEAR:m]
                if m <= _NEAR or cdist(C[i : i + 1], rest, "sqeuclidean").min() >= r2[i]:
                    return C[i]
        self.n_fallback += 1
        return last
