"""Random search / random shooting (RS, appendix G): independent samples from the space."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lap3._checks import check_config_fields
from lap3.base import IntArray, Optimizer
from lap3.space import FloatArray, Space


@dataclass(frozen=True)
class RandomSearchConfig:
    """Options of :class:`RandomSearch`.

    Attributes:
        sigma: Standard deviation of the samples in an unbounded space; None uses the space's
            ``sigma0``. The authors' random shooting on the navigation tasks draws every action
            from N(0, 1) (their ``cmaes_sigma_mult`` default), while sigma0 = 8 there is
            LaP3's initial spread. Ignored for a box (uniform samples).
    """

    sigma: float | None = None

    def __post_init__(self) -> None:
        check_config_fields(self)  # types; numpy scalars -> Python
        if self.sigma is not None and not (np.isfinite(self.sigma) and self.sigma > 0):
            raise ValueError(f"sigma: expected a positive number or None, got {self.sigma!r}")


class RandomSearch(Optimizer):
    """Uniform samples in a box, samples N(x0, sigma^2 I) in an unbounded space (sigma: the
    option, else the space's sigma0)."""

    name = "random"
    Config = RandomSearchConfig
    config: RandomSearchConfig

    def _setup(self) -> None:
        sp, sigma = self.space, self.config.sigma
        unbounded = sp.lower is None or sp.upper is None
        self._draw_space = Space.gaussian(sp.x0, sigma) if sigma is not None and unbounded else sp

    def _ask(self, n: int, tickets: IntArray) -> FloatArray:
        return self._draw_space.sample_uniform(self.rng, n)

    def _tell(self, X: FloatArray, values: FloatArray, features: FloatArray | None,
              tickets: IntArray, indices: IntArray) -> None:
        pass
