"""MPPI (Williams et al. 2017): path-integral update, options, NaN safety, checkpoints."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

import lap3
import lap3.optimizers.mppi  # noqa: F401  (registers "mppi" even before the package does)
from lap3 import Optimizer, Space, make_optimizer
from lap3.optimizers.mppi import MPPI, mppi_weights


def sphere(X: np.ndarray) -> np.ndarray:
    return np.sum((np.atleast_2d(X) - 1.5) ** 2, axis=1)


def make(space: Space, seed: int, **options: Any) -> MPPI:
    opt = make_optimizer("mppi", space, seed=seed, **options)
    assert isinstance(opt, MPPI)
    return opt


def test_update_matches_hand_computation() -> None:
    sp = Space.box(-5.0, 5.0, dim=2)
    opt = make(sp, 0, popsize=4, temperature=0.5, normalize=False,
                         sigma=1.0)
    X = opt.ask(4)
    S = np.array([3.0, 1.0, 2.0, 5.0])
    opt.tell(X[::-1], S[::-1])  # told out of order
    e = np.exp(-(S - 1.0) / 0.5)
    w = e / e.sum()
    np.testing.assert_allclose(opt.mean, w @ X, rtol=1e-12)
    assert opt.weights is not None
    np.testing.assert_allclose(opt.weights, w, rtol=1e-12)
    assert opt.n_generations == 1

    # normalize + smoothing on the next generation
    opt2 = make(sp, 1, popsize=4, temperature=0.5, alpha=0.25)
    u0 = opt2.mean.copy()
    X2 = opt2.ask(3)
    X2 = np.vstack([X2, opt2.ask(1)])
    S2 = np.array([10.0, 30.0, 20.0, 50.0])
    opt2.tell(X2[2:], S2[2:])
    np.testing.assert_array_equal(opt2.mean, u0)  # generation not complete yet
    opt2.tell(X2[:2], S2[:2])
    e2 = np.exp(-(S2 - 10.0) / 40.0 / 0.5)
    np.testing.assert_allclose(opt2.mean, 0.25 * u0 + 0.75 * (e2 / e2.sum()) @ X2, rtol=1e-12)


def test_lower_temperature_moves_closer_to_best() -> None:
    sp = Space.gaussian(np.zeros(3), 1.0)
    dists = []
    for lam in (10.0, 1.0, 0.1, 0.01):
        opt = make(sp, 5, popsize=20, temperature=lam)
        X = opt.ask(20)
        v = sphere(X)
        opt.tell(X, v)
        dists.append(float(np.linalg.norm(opt.mean - X[np.argmin(v)])))
    assert all(a > b for a, b in zip(dists, dists[1:], strict=False))
    assert dists[-1] < 0.1 * dists[0]


def test_include_mean_first_candidate_is_mean() -> None:
    sp = Space.box(-5.0, 5.0, dim=3)
    opt = make(sp, 2, popsize=6)
    for _ in range(3):
        u = opt.mean.copy()
        X = opt.ask(6)
        np.testing.assert_array_equal(X[0], u)
        assert not np.any(np.all(X[1:] == u, axis=1))
        opt.tell(X, sphere(X))
    off = make(sp, 2, popsize=6, include_mean=False)
    assert not np.array_equal(off.ask(1)[0], off.mean)


def test_non_finite_values_do_not_produce_nan_means() -> None:
    sp = Space.box(-1.0, 1.0, dim=3)
    opt = make(sp, 0, popsize=8, temperature=0.1)
    assert sp.lower is not None and sp.upper is not None
    rng = np.random.default_rng(0)
    for k in range(10):
        X = opt.ask(8)
        v = sphere(X)
        v[rng.random(8) < 0.5] = np.nan
        v[rng.random(8) < 0.2] = np.inf
        if k == 3:
            v[:] = np.nan  # a generation with no usable cost keeps the mean
        before = opt.mean.copy()
        opt.tell(X, v)
        if k == 3:
            np.testing.assert_array_equal(opt.mean, before)
        assert np.all(np.isfinite(opt.mean))
        assert np.all(opt.mean >= sp.lower) and np.all(opt.mean <= sp.upper)
        assert opt.weights is not None and np.isclose(opt.weights.sum(), 1.0)
        assert np.all(opt.weights[~np.isfinite(v)] == 0.0) or k == 3
    w = mppi_weights(np.array([0.0, 1e300, -1e300]), 1e-300, normalize=False)
    assert np.all(np.isfinite(w)) and w.sum() == 1.0 and w[2] == 1.0


@pytest.mark.parametrize(
    "options",
    [{"popsize": 1}, {"popsize": 2.5}, {"sigma": 0.0}, {"sigma": np.nan},
     {"temperature": 0.0}, {"temperature": np.inf}, {"alpha": 1.0}, {"alpha": -0.1},
     {"normalize": "yes"}, {"include_mean": 1}],
)
def test_bad_options(options: dict[str, Any]) -> None:
    (name,) = options
    with pytest.raises(ValueError, match=name):
        make_optimizer("mppi", Space.box(-1, 1, dim=2), seed=0, **options)


def test_beats_random_search_with_twice_the_budget() -> None:
    wins = 0
    for s in range(4):
        mine = lap3.minimize(sphere, (-5, 5), 600, method="mppi", dim=4, seed=s,
                             vectorized=True).fun
        rand = lap3.minimize(sphere, (-5, 5), 1200, method="random", dim=4, seed=s,
                             vectorized=True).fun
        wins += mine < rand
    assert wins >= 3


def test_same_seed_same_history() -> None:
    runs = [lap3.minimize(sphere, (-5, 5), 150, method="mppi", dim=3, seed=s, vectorized=True,
                          popsize=10) for s in (7, 7, 8)]
    a, b, c = (r.history.X for r in runs)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def _drive(opt: Optimizer, sizes: list[int]) -> list[np.ndarray]:
    out = []
    for k, n in enumerate(sizes):
        X = opt.ask(n)
        out.append(X)
        order = np.arange(n)[:: -1 if k % 2 else 1]
        v = sphere(X[order])
        if k == 1:
            v[0] = np.nan
        opt.tell(X[order], v)
    return out


def test_checkpoint_resume_is_exact() -> None:
    sp = Space.gaussian(np.array([1.0, -2.0, 0.5]), 2.0)
    opts = {"popsize": 6, "temperature": 0.3, "alpha": 0.1}
    ref = make(sp, 11, **opts)
    part = make(sp, 11, **opts)
    for o in (ref, part):
        _drive(o, [5, 7, 1, 4])
        X = o.ask(4)
        o.tell(X[:1], sphere(X[:1]))  # mid-generation: three asked points are pending
        o.tell(np.full((1, 3), 0.5), [np.inf])  # an unasked point
    state = part.state_dict()
    safe = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in state.items()}
    resumed = [Optimizer.from_state_dict(state),
               Optimizer.from_state_dict(json.loads(json.dumps(safe)))]
    tails = [_drive(o, [3, 8, 2, 9]) for o in (ref, *resumed)]
    for r, tail in zip(resumed, tails[1:], strict=True):
        assert r.n_pending == ref.n_pending
        for x, y in zip(tails[0], tail, strict=True):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(r.store.X, ref.store.X)
        assert isinstance(r, MPPI)
        np.testing.assert_array_equal(r.mean, ref.mean)
