"""The TuRBO inner solver's GP (lap3.samplers.gp) against scikit-learn's, the same model."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

from lap3.samplers.gp import MaternGP, matern52
from lap3.samplers.turbo import _FRESH_ITERS, _REFERENCE_NOISE, _default_gp, _TwoStartLBFGS


def _sklearn(d: int) -> GaussianProcessRegressor:
    noise, nb = _REFERENCE_NOISE
    kernel = (ConstantKernel(1.0, (0.05, 20.0))
              * Matern(length_scale=np.full(d, 0.5), length_scale_bounds=(0.005, 2.0), nu=2.5)
              + WhiteKernel(noise, nb))
    return GaussianProcessRegressor(kernel=kernel, normalize_y=True, optimizer=None)


def _data(n: int, d: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    U = rng.random((n, d))
    return U, np.sin(3.0 * U[:, : min(d, 4)].sum(1)) + 0.1 * rng.standard_normal(n) + 5.0


def test_matern52_by_hand():
    """k(r) = (1 + sqrt5 r + 5 r^2 / 3) exp(-sqrt5 r), at r = 0 and r = 2."""
    k, base = matern52(np.array([0.0, 4.0]))
    r = 2.0
    assert k[0] == 1.0 and base[0] == 1.0
    assert k[1] == pytest.approx((1 + 5**0.5 * r + 5 * r * r / 3) * np.exp(-(5**0.5) * r), rel=1e-14)
    assert base[1] == pytest.approx((1 + 5**0.5 * r) * np.exp(-(5**0.5) * r), rel=1e-14)


def test_default_hyperparameters_are_turbos():
    gp = _default_gp(3, *_REFERENCE_NOISE)
    assert np.allclose(np.exp(gp.theta), [1.0, 0.5, 0.5, 0.5, 0.005])
    assert np.allclose(np.exp(gp.bounds[[0, 1, -1]]), [(0.05, 20.0), (0.005, 2.0), (5e-4, 0.2)])
    assert np.allclose(_sklearn(3).kernel.theta, gp.theta)
    assert np.allclose(_sklearn(3).kernel.bounds, gp.bounds)


@pytest.mark.parametrize(("n", "d"), [(25, 3), (60, 40)])
def test_likelihood_and_gradient_equal_sklearns(n, d):
    U, y = _data(n, d)
    ref = _sklearn(d).fit(U, y)
    gp = _default_gp(d, *_REFERENCE_NOISE).fit(U, y)
    rng = np.random.default_rng(1)
    for _ in range(3):
        theta = gp.theta + 0.5 * rng.standard_normal(gp.theta.size)
        want, want_grad = ref.log_marginal_likelihood(theta, eval_gradient=True)
        got, grad = gp.log_marginal_likelihood(theta, eval_gradient=True)
        assert got == pytest.approx(want, rel=1e-10)
        assert np.allclose(grad, want_grad, rtol=1e-8, atol=1e-8 * np.abs(want_grad).max())


def test_gradient_equals_finite_differences():
    """An oracle independent of scikit-learn: central differences of the likelihood."""
    U, y = _data(20, 4, seed=2)
    gp = _default_gp(4, *_REFERENCE_NOISE).fit(U, y)
    theta = gp.theta + np.array([0.3, -0.2, 0.4, 0.1, -0.5, 1.0])
    _, grad = gp.log_marginal_likelihood(theta, eval_gradient=True)
    h = 1e-6
    for i in range(theta.size):
        e = np.zeros_like(theta)
        e[i] = h
        fd = (gp.log_marginal_likelihood(theta + e)[0] - gp.log_marginal_likelihood(theta - e)[0]) / (2 * h)
        assert grad[i] == pytest.approx(fd, rel=1e-5, abs=1e-6)


def test_fit_and_posterior_equal_sklearns():
    """The same L-BFGS from the same start reaches the same hyperparameters; the posterior mean
    and the joint covariance (noise on its diagonal) equal scikit-learn's at those."""
    d = 6
    U, y = _data(50, d, seed=3)
    start = _sklearn(d).kernel.theta
    ref = GaussianProcessRegressor(kernel=_sklearn(d).kernel, normalize_y=True,
                                   optimizer=_TwoStartLBFGS(start, _FRESH_ITERS))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        ref.fit(U, y)
    gp = _default_gp(d, *_REFERENCE_NOISE).fit(U, y, _TwoStartLBFGS(start, _FRESH_ITERS))
    assert np.allclose(gp.theta, ref.kernel_.theta, atol=1e-6)
    assert gp.lml_value == pytest.approx(ref.log_marginal_likelihood_value_, rel=1e-9)
    C = np.random.default_rng(4).random((40, d))
    want_mean, want_cov = ref.predict(C, return_cov=True)
    mean, cov = gp.predict(C, return_cov=True)
    assert np.allclose(mean, want_mean, rtol=1e-9, atol=1e-9)
    assert np.allclose(cov, want_cov, rtol=1e-8, atol=1e-10)
    assert np.allclose(gp.predict(C), want_mean, rtol=1e-9, atol=1e-9)
    assert np.allclose(gp.length_scale, ref.kernel_.k1.k2.length_scale, atol=1e-6)


def test_posterior_interpolates_training_points():
    """With little noise the mean passes (almost) through the targets, in their units."""
    U, y = _data(15, 2, seed=5)
    gp = _default_gp(2, 1e-6, (1e-6, 1e-6)).fit(U, y)
    assert np.allclose(gp.predict(U), y, atol=1e-3 * np.ptp(y))


def test_bad_bounds_shape_is_named():
    with pytest.raises(ValueError, match="bounds"):
        MaternGP(np.zeros(4), np.zeros((3, 2)))
