"""Random search / random shooting (RS, appendix G): independent samples from the space."""

from __future__ import annotations

from lap3.base import IntArray, NoConfig, Optimizer
from lap3.space import FloatArray


class RandomSearch(Optimizer):
    """Uniform samples in a box, prior samples N(x0, sigma0^2 I) in an unbounded space."""

    name = "random"
    Config = NoConfig

    def _setup(self) -> None:
        pass

    def _ask(self, n: int, tickets: IntArray) -> FloatArray:
        return self.space.sample_uniform(self.rng, n)

    def _tell(self, X: FloatArray, values: FloatArray, features: FloatArray | None,
              tickets: IntArray, indices: IntArray) -> None:
        pass
