"""Uniform (or scrambled Sobol) inner sampler inside the selected leaf (the "-uniform" sampler)."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.stats import qmc

from lap3.samplers.base import LeafContext, _in_region
from lap3.space import FloatArray, Space


class UniformSampler:
    """Uniform (or scrambled Sobol) samples in the leaf.

    With a region test: rejection sampling inside the bounding box of the leaf's samples.
    Without one: uniform in that bounding box (the region's samples span it).
    """

    def __init__(self, space: Space, rng: np.random.Generator, sobol: bool = True,
                 region_tries: int = 8) -> None:
        self.space = space
        self.rng = rng
        self.sobol = sobol
        self.region_tries = region_tries

    def on_rebuild(self) -> None:
        """Nothing to do."""

    def propose(self, ctx: LeafContext, n: int) -> tuple[FloatArray, list[Any]]:
        """Uniform candidates in the leaf's bounding box (rejection-sampled into the region)."""
        lo = ctx.X.min(axis=0)
        hi = ctx.X.max(axis=0)
        width = np.maximum(hi - lo, 1e-9 * (1 + np.abs(lo)))
        d = self.space.dim

        def draw(m: int, shrink: float) -> FloatArray:
            if self.sobol:
                eng = qmc.Sobol(d, scramble=True, seed=self.rng)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # balance warning for m != 2^k
                    u = eng.random(m)
            else:
                u = self.rng.random((m, d))
            return lo + (0.5 - 0.5 * shrink) * width + u * (shrink * width)

        return _in_region(ctx.region, self.space, n, draw, self.region_tries), [None] * n

    def observe(self, tokens: list[Any], values: FloatArray, indices: NDArray[np.intp]) -> None:
        """Uniform sampling keeps no state."""
