import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402


def sphere(X: np.ndarray) -> np.ndarray:
    return (np.atleast_2d(X) ** 2).sum(axis=1)


def ackley(X: np.ndarray) -> np.ndarray:
    X = np.atleast_2d(X)
    return (-20 * np.exp(-0.2 * np.sqrt((X**2).mean(1))) - np.exp(np.cos(2 * np.pi * X).mean(1))
            + 20 + np.e)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
