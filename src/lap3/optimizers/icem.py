"""iCEM (Pinneri et al. 2020, "Sample-efficient Cross-Entropy Method for Real-time Planning"),
a modern CEM peer the project compares against (docs/protocol.md §3).

Three of iCEM's changes to :class:`lap3.optimizers.cem.CEM` apply to a fixed-budget optimiser:

* **Coloured noise**: candidates are mean + std * eps with eps Gaussian noise whose power
  spectral density along the time axis falls as 1 / f^beta (beta = 2 in the paper for most
  tasks; beta = 0 is CEM's white noise). Smooth, low-frequency action sequences explore farther.
* **Elite retention**: a fraction ``keep_elites`` of the previous generation's elites competes
  again in the next elite selection (their values are known; they are not re-evaluated).
* **Momentum**: mean and std are smoothed, new = alpha * old + (1 - alpha) * elite estimate
  (alpha = 0.1 in the paper).

Optionally (``pop_decay`` > 1) the population shrinks by that factor each generation down to
``min_popsize``, as iCEM does over the iterations of one planning step.

The optimised vector is read as a flattened sequence of shape (``horizon``, D / ``horizon``),
row-major, as :class:`lap3.Planner` flattens (H, A) plans; ``horizon=None`` treats the whole
vector as one sequence (one coordinate per time step).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lap3.base import IntArray
from lap3.optimizers.cem import CEM, CEMConfig
from lap3.samplers.noise import colored_noise
from lap3.space import FloatArray

__all__ = ["ICEM", "ICEMConfig", "colored_noise"]


@dataclass(frozen=True)
class ICEMConfig(CEMConfig):
    """Options of :class:`ICEM` (CEM's, with iCEM's defaults).

    Attributes:
        noise_beta: Colour exponent beta of the sampling noise (0: white, as CEM).
        horizon: Time steps of the flattened sequence (None: every coordinate is a step).
        keep_elites: Fraction of the elites carried into the next elite selection.
        pop_decay: Population divided by this factor every generation (1: constant).
        min_popsize: Floor of the decaying population.
    """

    alpha: float = 0.1
    noise_beta: float = 2.0
    horizon: int | None = None
    keep_elites: float = 0.3
    pop_decay: float = 1.0
    min_popsize: int = 10

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (np.isfinite(self.noise_beta) and 0.0 <= self.noise_beta <= 4.0):
            raise ValueError(f"noise_beta: expected a number in [0, 4], got {self.noise_beta!r}")
        if self.horizon is not None and (isinstance(self.horizon, bool)
                                         or not isinstance(self.horizon, int | np.integer)
                                         or self.horizon < 1):
            raise ValueError(f"horizon: expected a positive integer or None, got {self.horizon!r}")
        if not 0.0 <= float(self.keep_elites) <= 1.0:
            raise ValueError(f"keep_elites: expected a number in [0, 1], got {self.keep_elites!r}")
        if not (np.isfinite(self.pop_decay) and self.pop_decay >= 1.0):
            raise ValueError(f"pop_decay: expected a number >= 1, got {self.pop_decay!r}")
        if (isinstance(self.min_popsize, bool) or not isinstance(self.min_popsize, int | np.integer)
                or self.min_popsize < 2):
            raise ValueError(f"min_popsize: expected an integer >= 2, got {self.min_popsize!r}")


class ICEM(CEM):
    """iCEM: CEM with coloured noise, elite retention and momentum (see the module docstring).

    Raises:
        ValueError: when ``horizon`` does not divide the space's dimension.
    """

    name = "icem"
    Config = ICEMConfig
    config: ICEMConfig

    def _setup(self) -> None:
        super()._setup()
        c = self.config
        steps = self.dim if c.horizon is None else int(c.horizon)
        if self.dim % steps:
            raise ValueError(f"horizon: {steps} does not divide the dimension {self.dim}")
        self._shape = (steps, self.dim // steps)
        self._kept = np.zeros(0, dtype=np.intp)  # store rows of the retained elites

    def _generation_size(self, generation: int) -> int:
        c = self.config
        if c.pop_decay == 1.0:
            return c.popsize
        return max(min(c.min_popsize, c.popsize), round(c.popsize * c.pop_decay ** -generation))

    def _sample(self, n: int) -> FloatArray:
        eps = colored_noise(self.rng, self.config.noise_beta, n, *self._shape)
        return self.mean + self.std * eps.reshape(n, self.dim)

    def _elite_pool(self, gen: dict[str, Any]) -> IntArray:
        """The generation's members and the elites retained from the previous update."""
        return np.concatenate([gen["idx"], self._kept])

    def _kept_elites(self, elite_rows: IntArray) -> None:
        self._kept = elite_rows[: int(np.ceil(self.config.keep_elites * len(elite_rows)))]
