"""The final elitist phase of LaP3's black-box search (``polish``; lap3, not in the paper; the
default since 2026-12-25 with f = 0.5 and the CMA-ES sampler, off in the paper's and the
planning presets).

With ``polish=f`` and a known budget B (``budget_hint``, which :func:`lap3.minimize` fills in),
LaP3 searches as usual for (1 - f) B evaluations and then spends the last f B on one elitist
CMA-ES run (pycma's plus-selection, ``CMA_elitist``) started at the best sample. Its step size is
the mean per-coordinate standard deviation of the best live persistent CMA-ES run (the scale the
search had reached around its best point), or, when none is alive, 2 % of the box's mean width
(10 % of sigma0 on an unbounded space). The tree is no longer rebuilt or walked.

An elitist run keeps its best point in every selection, so on a rugged landscape its step size
falls and it climbs the basin it starts in, where a non-elitist run keeps wandering. On BBOB
that is what helps the weakly structured multimodal functions (docs/algorithm.md §6).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from lap3.samplers.cmaes import CMAStream
from lap3.space import FloatArray, Space

BOX_STEP = 0.02
"""Step size of a polish run with no live CMA-ES run, as a fraction of the box's mean width."""
PRIOR_STEP = 0.1
"""The same on an unbounded space, as a fraction of sigma0."""


DEFAULT_SHARE = 0.5
"""The share of ``polish=None`` with the CMA-ES sampler (chosen on BBOB, docs/algorithm.md §6)."""


def polish_share(polish: float | None, sampler: str) -> float:
    """The budget share of the polish run: ``polish`` as given, or for None
    :data:`DEFAULT_SHARE` with the CMA-ES sampler and 0 with the others (on the categorical
    sampler's argmax logits a Gaussian step around the best plan changes nothing; TuRBO and
    uniform sampling were not measured with it)."""
    if polish is None:
        return DEFAULT_SHARE if sampler == "cmaes" else 0.0
    return float(polish)


def polish_start(total: int | None, fraction: float) -> int | None:
    """Evaluations told before the polish run starts (None: no polish)."""
    if not fraction or total is None:
        return None
    return int(round((1.0 - fraction) * total))


def polish_step(space: Space, sampler: Any) -> float:
    """The polish run's initial step size (see the module docstring): from the live runs of a
    CMA-ES ``sampler`` (its ``streams``, objects with ``best_value`` and ``cma``), if any."""
    live = list(getattr(sampler, "streams", {}).values())
    if live:
        best = min(live, key=lambda s: s.best_value)
        return float(np.mean(best.cma.es.stds))
    if space.lower is not None and space.upper is not None:
        return BOX_STEP * float(np.mean(space.upper - space.lower))
    return PRIOR_STEP * float(np.mean(space.sigma0))


def polish_run(space: Space, rng: np.random.Generator, x: FloatArray | None,
               sigma: float) -> CMAStream:
    """The elitist CMA-ES run of the final phase, started at the best sample ``x`` with step
    ``sigma`` (:data:`BOX_STEP` if that is not a positive number), on its own random stream;
    asked and told in any batch sizes."""
    if x is None:
        raise ValueError("polish: no sample told yet to start from")
    if not (math.isfinite(sigma) and sigma > 0):
        sigma = BOX_STEP
    return CMAStream(np.asarray(x, dtype=float), sigma, rng, space, options={"CMA_elitist": True})
