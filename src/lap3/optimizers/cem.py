"""Cross-entropy method (CEM, appendix G): a diagonal Gaussian refitted to the elites.

Each generation draws ``popsize`` (N) candidates from N(mean, diag(std^2)), clipped into the box
when the space is bounded. When all N are told, the mean (and, by default, the per-coordinate
std) is refitted on the best ``elite_frac * N`` (N_e = N/10 in the appendix) members. The initial
mean is the space's ``x0`` and the initial std is ``sigma`` (appendix G tunes it in {1, 2, 4, 8}).

The appendix text keeps σ fixed and only moves the mean; ``fit_std=False`` gives that variant.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lap3._checks import check_config_fields
from lap3._numerics import mean_std
from lap3.base import IntArray
from lap3.optimizers._population import PopulationOptimizer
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
        check_config_fields(self)  # types; numpy scalars -> Python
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


class CEM(PopulationOptimizer):
    """Cross-entropy method with a diagonal Gaussian (appendix G baseline).

    Generations are handed out and told in any batch sizes (see
    :class:`~lap3.optimizers._population.PopulationOptimizer`).
    """

    name = "cem"
    Config = CEMConfig
    config: CEMConfig

    def _setup(self) -> None:
        super()._setup()
        sigma = self.space.sigma0 if self.config.sigma is None else float(self.config.sigma)
        self.mean: FloatArray = self.space.x0.astype(float).copy()
        self.std: FloatArray = np.full(self.dim, sigma)

    def _sample(self, n: int) -> FloatArray:
        return self.mean + self.std * self.rng.standard_normal((n, self.dim))

    def _elite_pool(self, gen: dict[str, Any]) -> IntArray:
        """Store rows competing for the elites: the generation's members."""
        rows: IntArray = gen["idx"]
        return rows

    def _kept_elites(self, elite_rows: IntArray) -> None:
        """Called with the elites' store rows after an update (CEM keeps none)."""

    def _update(self, gen: dict[str, Any]) -> None:
        rows = self._elite_pool(gen)
        # Rank-safe values of the whole store at update time, so NaN/inf told in an earlier
        # batch of this generation still rank worst against values told later.
        vals = self.store.clean_values()[rows]
        elite_rows = rows[np.argsort(vals, kind="stable")[: self.config.n_elite]]
        elites = self.store.X[elite_rows]
        a = float(self.config.alpha)
        e_mean, e_std = mean_std(elites)  # no overflow for huge boxes
        self.mean = a * self.mean + (1.0 - a) * e_mean
        if self.config.fit_std:
            std = e_std if len(elites) > 1 else self.std
            self.std = np.maximum(a * self.std + (1.0 - a) * std, self.config.min_std)
        self._kept_elites(elite_rows)
