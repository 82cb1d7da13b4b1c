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


def assert_resumes_exactly(method: str, space, f, steps: int, q: int = 3, seed: int = 0,
                           **options) -> None:
    """A run of ``steps`` asks of ``q`` equals one stopped halfway and resumed from its
    ``state_dict`` in a fresh optimiser (made with another seed, which the state overrides)."""
    from lap3.registry import make_optimizer

    ref = make_optimizer(method, space, seed=seed, **options)
    half = make_optimizer(method, space, seed=seed, **options)
    for opt, n in ((ref, steps), (half, steps // 2)):
        for _ in range(n):
            X = opt.ask(q)
            opt.tell(X, f(X))
    resumed = make_optimizer(method, space, seed=seed + 1, **options)
    resumed.load_state_dict(half.state_dict())
    for _ in range(steps - steps // 2):
        X = resumed.ask(q)
        resumed.tell(X, f(X))
    assert np.array_equal(resumed.store.X, ref.store.X)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
