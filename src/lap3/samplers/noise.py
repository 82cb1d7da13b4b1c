"""Time-correlated Gaussian noise for sequence-shaped search spaces.

iCEM (Pinneri et al. 2020) samples action sequences with coloured noise: a power spectral
density falling as 1 / f^beta along the time axis gives smooth, far-reaching plans where white
noise (beta = 0) gives a random walk around the start. iCEM (:mod:`lap3.optimizers.icem`) and
LaP3's inner sampler (``LaP3Config.noise_beta``, :mod:`lap3.samplers.cmaes`) draw from here.
"""

from __future__ import annotations

import numpy as np

from lap3.space import FloatArray


def colored_noise(rng: np.random.Generator, beta: float, n: int, steps: int,
                  channels: int) -> FloatArray:
    """Unit-variance Gaussian noise of shape (n, steps, channels) with power spectral density
    proportional to 1 / f^beta along the ``steps`` axis (the frequency-domain construction of
    Timmer and Koenig 1995, as in iCEM); beta = 0 is white noise."""
    if beta == 0 or steps < 2:
        return rng.standard_normal((n, steps, channels))
    f = np.fft.rfftfreq(steps)
    f[f < 1.0 / steps] = 1.0 / steps  # the zero frequency gets the lowest non-zero one's scale
    scale = f ** (-beta / 2.0)
    shape = (n, channels, scale.size)
    re = rng.standard_normal(shape) * scale
    im = rng.standard_normal(shape) * scale
    # irfft: y_t = (X_0 + 2 sum_k Re(X_k e^{2 pi i k t / T}) [+ X_{T/2} (-1)^t]) / T. With the
    # real components scaled by sqrt(2), each bin k contributes 4 scale_k^2 / T^2 and the real
    # ones (zero, Nyquist) 2 scale^2 / T^2 to the variance; dividing by its root gives exactly 1.
    var = 4.0 * np.sum(scale**2) - 2.0 * scale[0] ** 2
    im[..., 0] = 0.0
    re[..., 0] *= np.sqrt(2.0)
    if steps % 2 == 0:
        im[..., -1] = 0.0
        re[..., -1] *= np.sqrt(2.0)
        var -= 2.0 * scale[-1] ** 2
    y = np.fft.irfft(re + 1j * im, n=steps, axis=-1) * (steps / np.sqrt(var))
    return np.swapaxes(y, 1, 2)


def sequence_noise(rng: np.random.Generator, beta: float, n: int, dim: int,
                   horizon: int | None) -> FloatArray:
    """``n`` unit-variance draws of a flattened (``horizon``, dim / ``horizon``) sequence,
    row-major as :class:`lap3.Planner` flattens plans, coloured with ``beta`` along the time axis
    (``horizon=None``: every coordinate is a time step); shape (n, dim). With beta = 0 this is
    exactly ``rng.standard_normal((n, dim))``.

    Raises:
        ValueError: when ``horizon`` does not divide ``dim``.
    """
    if beta == 0:
        return rng.standard_normal((n, dim))
    steps = dim if horizon is None else int(horizon)
    if steps < 1 or dim % steps:
        raise ValueError(f"horizon: {steps} does not divide the dimension {dim}")
    return colored_noise(rng, beta, n, steps, dim // steps).reshape(n, dim)
