"""The Gaussian process of the TuRBO inner solver (appendix F.8; docs/algorithm.md §6).

An exact GP with an output scale times a Matern 5/2 kernel with one length scale per coordinate
(ARD), plus a noise term, on standardised targets: the model of TuRBO-1 (Eriksson et al. 2019)
and, with the same parametrisation, scikit-learn's ``ConstantKernel * Matern(nu=2.5) +
WhiteKernel`` with ``normalize_y=True``. The hyperparameters ``theta`` are logarithms in that
order: output scale, the D length scales, noise.

What it adds over scikit-learn's general kernels is the gradient of the log marginal likelihood
with respect to the D length scales in O(n^2 D) time and O(n^2) memory, through matrix
products, instead of an (n, n, D) tensor of kernel derivatives. With n = 200 points in
D = 768 dimensions (a navigation action sequence) a fit is about two orders of magnitude faster.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.linalg import cho_solve, solve_triangular

from lap3.space import FloatArray

_SQRT5 = math.sqrt(5.0)
_JITTER = 1e-10  # scikit-learn's ``alpha``: added to the training diagonal
_LOG_2PI = math.log(2.0 * math.pi)

Optimizer = Callable[[Callable[[FloatArray], tuple[float, FloatArray]], FloatArray, FloatArray],
                     tuple[FloatArray, float]]
"""scikit-learn's GP optimiser protocol: (objective, initial theta, bounds) -> (theta, value),
the objective returning the negative log marginal likelihood and its gradient."""


def _scaled(X: FloatArray, theta: FloatArray) -> FloatArray:
    """Coordinates over their length scales, centred (for the distance expansion)."""
    Z = X / np.exp(theta[1:-1])
    return Z - Z.mean(axis=0)


def _sqdist(A: FloatArray, B: FloatArray) -> FloatArray:
    d2 = (A * A).sum(1)[:, None] + (B * B).sum(1)[None, :] - 2.0 * (A @ B.T)
    return np.maximum(d2, 0.0)


def _lml(L: Any, alpha: FloatArray, y: FloatArray) -> float:
    """Log marginal likelihood from the Cholesky factor L of the covariance and alpha = K^-1 y."""
    return -0.5 * float(y @ alpha) - float(np.log(np.diag(L)).sum()) - 0.5 * y.size * _LOG_2PI


def matern52(d2: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Matern 5/2 correlation at squared scaled distances ``d2``, and (1 + sqrt5 r) exp(-sqrt5 r),
    the factor of its derivative: d k / d log l_d = 5/3 (1 + sqrt5 r) exp(-sqrt5 r) D_d for
    D_d = (x_d - x'_d)^2 / l_d^2."""
    r = np.sqrt(d2)
    e = np.exp(-_SQRT5 * r)
    base = (1.0 + _SQRT5 * r) * e
    return base + (5.0 / 3.0) * d2 * e, base


class MaternGP:
    """Exact GP regression with an ARD Matern 5/2 kernel (see the module docstring).

    Args:
        theta: Initial log hyperparameters (output scale, D length scales, noise).
        bounds: (D + 2, 2) bounds of ``theta`` (logarithms).
    """

    def __init__(self, theta: FloatArray, bounds: FloatArray) -> None:
        self.theta = np.asarray(theta, dtype=float).copy()
        self.bounds = np.asarray(bounds, dtype=float)
        if self.bounds.shape != (self.theta.size, 2):
            raise ValueError(f"bounds: expected shape ({self.theta.size}, 2), "
                             f"got {self.bounds.shape}")
        self.lml_value = -math.inf

    @property
    def length_scale(self) -> FloatArray:
        """The fitted length scales."""
        return np.exp(self.theta[1:-1])

    def log_marginal_likelihood(self, theta: FloatArray,
                                eval_gradient: bool = False) -> tuple[float, FloatArray]:
        """Log marginal likelihood of the standardised training targets at ``theta``, and its
        gradient with respect to ``theta`` (zeros unless ``eval_gradient``; -inf and zeros where
        the covariance is not positive definite, as scikit-learn)."""
        y = self._y
        n = y.size
        c, noise = math.exp(theta[0]), math.exp(theta[-1])
        Z, k, base = self._train_corr(theta)
        K = c * k
        K[np.diag_indices(n)] += noise + _JITTER
        try:
            L = np.linalg.cholesky(K)
        except np.linalg.LinAlgError:
            return -math.inf, np.zeros_like(theta)
        alpha = cho_solve((L, True), y)
        lml = _lml(L, alpha, y)
        grad = np.zeros_like(theta)
        if eval_gradient:
            W = np.outer(alpha, alpha) - cho_solve((L, True), np.eye(n))
            grad[0] = 0.5 * float((W * (c * k)).sum())
            grad[-1] = 0.5 * noise * float(np.trace(W))
            G = (0.5 * c * 5.0 / 3.0) * W * base
            s = G.sum(axis=1)
            grad[1:-1] = 2.0 * (s @ (Z * Z)) - 2.0 * ((G @ Z) * Z).sum(axis=0)
        return lml, grad

    def fit(self, X: FloatArray, y: FloatArray, optimizer: Optimizer | None = None) -> MaternGP:
        """Fit on ``X`` (n, D) and targets ``y`` (n,); with an ``optimizer``, the
        hyperparameters maximise the marginal likelihood from the current ``theta``."""
        self._X = np.asarray(X, dtype=float)
        y = np.asarray(y, dtype=float)
        self._y_mean = float(y.mean())
        std = float(y.std())
        self._y_std = std if std > 0 else 1.0
        self._y = (y - self._y_mean) / self._y_std
        if optimizer is not None:
            def objective(theta: FloatArray) -> tuple[float, FloatArray]:
                lml, grad = self.log_marginal_likelihood(theta, eval_gradient=True)
                return -lml, -grad

            theta, _ = optimizer(objective, self.theta, self.bounds)
            self.theta = np.asarray(theta, dtype=float)
        self._factor()
        return self

    def _train_corr(self, theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The training points' scaled coordinates, their Matern correlations and the
        derivative factor (:func:`matern52`) at ``theta``."""
        Z = _scaled(self._X, theta)
        d2 = _sqdist(Z, Z)
        np.fill_diagonal(d2, 0.0)
        k, base = matern52(d2)
        return Z, k, base

    def _factor(self) -> None:
        """The training Cholesky factor at ``theta`` (more noise if it is not positive
        definite)."""
        n = self._y.size
        c, noise = math.exp(self.theta[0]), math.exp(self.theta[-1])
        K = c * self._train_corr(self.theta)[1]
        extra = 0.0
        for _ in range(8):
            try:
                self._L = np.linalg.cholesky(K + (noise + _JITTER + extra) * np.eye(n))
                break
            except np.linalg.LinAlgError:
                extra = max(10.0 * extra, 1e-8)
        else:  # pragma: no cover - hopeless
            raise np.linalg.LinAlgError("GP covariance is not positive definite")
        self._alpha = cho_solve((self._L, True), self._y)
        # the likelihood at theta: from this factor, unless it needed more noise (then -inf)
        self.lml_value = _lml(self._L, self._alpha, self._y) if extra == 0.0 else -math.inf

    def predict(self, C: FloatArray, return_cov: bool = False) -> Any:
        """Posterior mean at ``C`` (m, D) in the targets' units, and with ``return_cov`` the
        joint covariance of noisy observations there (scikit-learn's, noise on the diagonal)."""
        c, noise = math.exp(self.theta[0]), math.exp(self.theta[-1])
        inv_l = np.exp(-self.theta[1:-1])
        shift = (self._X * inv_l).mean(axis=0)
        Zx = self._X * inv_l - shift
        Zc = np.asarray(C, dtype=float) * inv_l - shift
        Ks = c * matern52(_sqdist(Zc, Zx))[0]
        mean = Ks @ self._alpha * self._y_std + self._y_mean
        if not return_cov:
            return mean
        V = solve_triangular(self._L, Ks.T, lower=True)
        d2 = _sqdist(Zc, Zc)
        np.fill_diagonal(d2, 0.0)
        cov = c * matern52(d2)[0] - V.T @ V
        cov[np.diag_indices_from(cov)] += noise
        return mean, cov * self._y_std**2
