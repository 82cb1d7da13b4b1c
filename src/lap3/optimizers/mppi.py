"""Model Predictive Path Integral control (MPPI; Williams et al. 2017), as in pytorch_mppi.

MPPI keeps a mean control sequence ``u`` (here: a point of the space, initially ``x0``) and a
FIXED per-coordinate noise std ``sigma``. Each generation draws ``popsize`` (N) candidates
``x_i = u + sigma * eps_i`` with ``eps_i ~ N(0, I)``, clipped into the box when the space is
bounded; with ``include_mean`` the first member is ``u`` itself (pytorch_mppi's zero-noise
sample). When all N are told, with costs ``S_i`` (the told values; lap3 minimises), the
path-integral update is::

    beta = min_i S_i
    w_i  = exp(-(S_i - beta) / lambda) / sum_j exp(-(S_j - beta) / lambda)
    u   <- alpha * u + (1 - alpha) * sum_i w_i x_i

``lambda`` is ``temperature``. With ``normalize`` (the default) ``S_i - beta`` is divided by the
generation's cost range ``max S - min S`` (when > 0) first, so ``lambda`` is scale-free: the
worst member gets relative weight ``exp(-1 / lambda)`` whatever the units of the costs.
Subtracting ``beta`` is the usual log-sum-exp shift; it does not change the weights.

Planners maximise returns by telling ``-return``, so the costs above are ``-return``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lap3._checks import check_config_fields
from lap3.base import IntArray
from lap3.optimizers._population import PopulationOptimizer
from lap3.space import FloatArray


@dataclass(frozen=True)
class MPPIConfig:
    """Options of :class:`MPPI`.

    Attributes:
        popsize: Number of samples N per generation.
        sigma: Fixed noise standard deviation (every coordinate); None uses the space's
            ``sigma0``.
        temperature: The MPPI temperature lambda > 0; lower values concentrate the weights on
            the best samples (lambda -> 0 picks the best sample). With ``normalize`` the
            worst sample's weight is ``exp(-1 / lambda)`` times the best's, so lambda = 1 is a
            soft update; about 0.1 concentrates the weights on the best few samples.
        normalize: Divide the shifted costs ``S_i - min S`` by the generation's cost range
            before applying ``temperature``, making lambda independent of the cost scale.
        alpha: Smoothing: u = alpha * u_old + (1 - alpha) * weighted mean (0: no smoothing).
        include_mean: Make the first sample of every generation the current mean (noise-free).
    """

    popsize: int = 100
    sigma: float | None = None
    temperature: float = 0.1
    normalize: bool = True
    alpha: float = 0.0
    include_mean: bool = True

    def __post_init__(self) -> None:
        check_config_fields(self)  # types; numpy scalars -> Python
        if (isinstance(self.popsize, bool) or not isinstance(self.popsize, int | np.integer)
                or self.popsize < 2):
            raise ValueError(f"popsize: expected an integer >= 2, got {self.popsize!r}")
        if self.sigma is not None and not (
                _is_number(self.sigma) and np.isfinite(self.sigma) and self.sigma > 0):
            raise ValueError(f"sigma: expected a positive number or None, got {self.sigma!r}")
        if not (_is_number(self.temperature) and np.isfinite(self.temperature)
                and self.temperature > 0):
            raise ValueError(
                f"temperature: expected a finite number > 0, got {self.temperature!r}")
        if not isinstance(self.normalize, bool | np.bool_):
            raise ValueError(f"normalize: expected True or False, got {self.normalize!r}")
        if not (_is_number(self.alpha) and 0.0 <= float(self.alpha) < 1.0):
            raise ValueError(f"alpha: expected a number in [0, 1), got {self.alpha!r}")
        if not isinstance(self.include_mean, bool | np.bool_):
            raise ValueError(f"include_mean: expected True or False, got {self.include_mean!r}")


def _is_number(x: Any) -> bool:
    return not isinstance(x, bool) and isinstance(x, int | float | np.integer | np.floating)


def mppi_weights(costs: FloatArray, temperature: float, normalize: bool = True,
                 valid: np.ndarray | None = None) -> FloatArray:
    """Path-integral weights ``w_i ∝ exp(-(S_i - min S) / lambda)`` of one generation.

    Args:
        costs: Finite costs S, shape (N,).
        temperature: lambda > 0.
        normalize: Divide ``S - min S`` by ``max S - min S`` (if > 0) first.
        valid: Optional boolean mask; members outside it get weight 0 (e.g. NaN costs).

    Returns:
        Finite, non-negative weights summing to 1. If every weight underflows the best valid
        member gets weight 1; if no member is valid the weights are uniform.
    """
    S = np.asarray(costs, dtype=float)
    ok = np.ones(S.shape, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    w = np.zeros_like(S)
    if not ok.any():
        return np.full_like(S, 1.0 / S.size)
    Sv = S[ok]
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        z = Sv - Sv.min()
        span = float(Sv.max() - Sv.min())
        if normalize and np.isfinite(span) and span > 0:
            z = z / span
        e = np.exp(-z / float(temperature))
    e[~np.isfinite(e)] = 0.0
    total = float(e.sum())
    if not (np.isfinite(total) and total > 0):
        e = np.zeros_like(Sv)
        e[int(np.argmin(Sv))] = 1.0
        total = 1.0
    w[ok] = e / total
    return w


class MPPI(PopulationOptimizer):
    """MPPI: fixed-noise Gaussian sampling around a mean moved by path-integral weights.

    A "modern peer" baseline for trajectory optimisation. Candidates are handed out from the
    current generation in any batch size; a fresh generation is sampled when the previous one
    has been fully handed out. A generation updates the mean as soon as all of its members are
    told (generations may complete in any order). NaN and +inf costs get weight 0. Told points
    that were never asked are stored but do not enter the update.
    """

    name = "mppi"
    Config = MPPIConfig
    config: MPPIConfig

    def _setup(self) -> None:
        super()._setup()
        sigma = self.space.sigma0 if self.config.sigma is None else float(self.config.sigma)
        self.mean: FloatArray = self.space.x0.astype(float).copy()
        self.std: FloatArray = np.full(self.dim, sigma)
        self.weights: FloatArray | None = None  # weights of the last update, for diagnostics

    def _sample(self, n: int) -> FloatArray:
        eps = self.rng.standard_normal((n, self.dim))
        if self.config.include_mean:
            eps[0] = 0.0  # the noise-free sample: the mean itself
        return self.mean + self.std * eps

    def _update(self, gen: dict[str, Any]) -> None:
        idx: IntArray = gen["idx"]
        raw = self.store.values[idx]
        # NaN/+inf get weight 0; -inf (the best possible) keeps its rank-safe finite value.
        valid = ~(np.isnan(raw) | np.isposinf(raw))
        if valid.any():
            costs = self.store.clean_values()[idx]
            w = mppi_weights(costs, float(self.config.temperature),
                             bool(self.config.normalize), valid)
            a = float(self.config.alpha)
            self.mean = a * self.mean + (1.0 - a) * (w @ self.store.X[idx])
            self.weights = w
        # else: no usable cost in this generation, the mean stays where it is
