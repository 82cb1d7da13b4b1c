"""The inner sampler a :class:`lap3.optimizers.lap3.LaP3Config` names (step 4 of the loop,
docs/algorithm.md §6): CMA-ES, TuRBO, the categorical sampler or uniform draws."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from lap3.samplers import (
    CategoricalSampler,
    CMAESSampler,
    InnerSampler,
    TuRBOSampler,
    UniformSampler,
)
from lap3.samplers.cmaes import resolve_stall
from lap3.space import Space

if TYPE_CHECKING:
    from lap3.optimizers.lap3 import LaP3Config


def inner_sampler(c: LaP3Config, space: Space, rng: np.random.Generator) -> InnerSampler:
    """``c.sampler``'s sampler on ``space`` (the searched space or a flow's latent), drawing
    from ``rng``."""
    if c.sampler == "cmaes":
        return CMAESSampler(space, rng, popsize=c.popsize, top_k=c.top_k,
                            sigma_mult=c.sigma_mult, sigma_min=c.sigma_min, persist=c.persist,
                            max_streams=c.max_streams, first_from_prior=c.first_from_prior,
                            first_wide=c.first_wide, warm_start=c.warm_start,
                            stall=resolve_stall(c.stall, space.dim), restart=c.restart,
                            elitist=c.elitist, noise_beta=c.noise_beta, horizon=c.horizon,
                            suffix=c.suffix, boundary=c.boundary)
    if c.sampler == "turbo":
        return TuRBOSampler(space, rng, batch=c.turbo_batch, fit=c.turbo_fit,
                            max_regions=c.max_streams, restart_design=c.turbo_restart_design)
    if c.sampler == "categorical":
        assert c.categories is not None
        return CategoricalSampler(space, rng, c.categories, c.mutation_rate, c.crossover,
                                  c.parents, schedule=c.mutation_schedule, shift=c.shift,
                                  suffix=c.suffix)
    return UniformSampler(space, rng)
