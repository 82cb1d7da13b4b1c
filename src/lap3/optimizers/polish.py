"""The final elitist phase of LaP3's black-box search (``polish``; lap3, not in the paper; the
default since 2026-12-25 with the CMA-ES sampler, f = 0.65 and ``polish_after="retired"`` since
that day's afternoon, off in the paper's and the planning presets).

With ``polish=f`` and a known budget B (``budget_hint``, which :func:`lap3.minimize` fills in),
LaP3 searches as usual for (1 - f) B evaluations and then spends what is left on one elitist
CMA-ES run (pycma's plus-selection, ``CMA_elitist``) started at the best sample. With
``polish_after="retired"`` it starts there only once a CMA-ES run of the search has ended
(retired after its stall streak, or stopped): a first run still improving at the mark goes on,
and the polish run begins when it ends, or never. Its step size is
the mean per-coordinate standard deviation of the best live persistent CMA-ES run (the scale the
search had reached around its best point), or, when none is alive, 2 % of the box's mean width
(10 % of sigma0 on an unbounded space). The tree is no longer rebuilt or walked. Since
2026-12-25's evening its covariance is diagonal (``polish_covariance="diagonal"``, pycma's
``CMA_diagonal``): a full matrix at D = 40 learns at a rate near 2 / D^2 a generation, so
in the polish run's 170 or so generations (2600 evaluations) it moves about a fifth of the way;
a diagonal one learns about D / 3 times faster (docs/algorithm.md §6).

An elitist run keeps its best point in every selection, so on a rugged landscape its step size
falls and it climbs the basin it starts in, where a non-elitist run keeps wandering. On BBOB
that is what helps the weakly structured multimodal functions. Where the landscape lets a
non-elitist run converge (Schaffer's f17 and f18 at D = 40) its first run never retires within
100 D evaluations, and cutting it short for the polish run cost regret: hence the wait
(docs/algorithm.md §6).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from lap3.samplers.cma_stream import CMAStream
from lap3.space import FloatArray, Space

BOX_STEP = 0.02
"""Step size of a polish run with no live CMA-ES run, as a fraction of the box's mean width."""
PRIOR_STEP = 0.1
"""The same on an unbounded space, as a fraction of sigma0."""


POLISH_AFTER = ("mark", "retired")
"""When the polish run starts (``polish_after``): at the share's mark, or there once a CMA-ES run
has ended (retired or stopped)."""

POLISH_COVARIANCE = ("diagonal", "full")
"""The polish run's covariance (``polish_covariance``): pycma's ``CMA_diagonal`` for the whole
run, or a full matrix."""

DEFAULT_SHARE = 0.65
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


def polish_due(at: int | None, after: str, ticket: int, n_told: int, sampler: Any) -> bool:
    """Whether the polish run starts (or goes on) at the ask whose first ticket is ``ticket``:
    past the mark ``at`` with something told, and for ``after="retired"`` once a run of the
    CMA-ES ``sampler`` has ended (its ``n_ended``). Once true it stays true."""
    if at is None or not n_told or ticket < at:
        return False
    return after == "mark" or getattr(sampler, "n_ended", 0) > 0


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
               sigma: float, boundary: str = "transform",
               covariance: str = "diagonal") -> CMAStream:
    """The elitist CMA-ES run of the final phase, started at the best sample ``x`` with step
    ``sigma`` (:data:`BOX_STEP` if that is not a positive number), on its own random stream,
    keeping to a box as ``boundary`` says (:class:`CMAStream`), with a diagonal or full
    ``covariance``; asked and told in any batch sizes."""
    if x is None:
        raise ValueError("polish: no sample told yet to start from")
    if not (math.isfinite(sigma) and sigma > 0):
        sigma = BOX_STEP
    if covariance not in POLISH_COVARIANCE:
        raise ValueError(f"polish covariance: expected one of "
                         f"{', '.join(map(repr, POLISH_COVARIANCE))}, got {covariance!r}")
    options = {"CMA_elitist": True, "CMA_diagonal": covariance == "diagonal"}
    return CMAStream(np.asarray(x, dtype=float), sigma, rng, space, options=options,
                     boundary=boundary)
