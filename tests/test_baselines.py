"""Baselines of appendix G: CEM, CMA-ES (with IPOP restarts) and VOO."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

import lap3
from lap3 import Optimizer, Space, make_optimizer
from lap3.optimizers import CEM, CMAES, VOO
from lap3.tasks import make_task

# Small configurations so generations turn over quickly in short runs.
SMALL: dict[str, dict[str, Any]] = {
    "cem": {"popsize": 12},
    "cmaes": {"popsize": 8, "restarts": True},
    "voo": {"exploration": 0.3},
}
METHODS = sorted(SMALL)
SPACES = {
    "box": Space.box(-5.0, 10.0, dim=4),
    "gauss": Space.gaussian(np.array([1.0, -2.0, 0.5, 3.0]), 2.0),
}


def sphere(X: np.ndarray) -> np.ndarray:
    return np.sum((np.atleast_2d(X) - 1.0) ** 2, axis=1)


def drive(opt: Optimizer, sizes: list[int], offset: int = 0) -> list[np.ndarray]:
    """Ask in the given batch sizes; tell each batch (odd batches in reverse order)."""
    asks = []
    for k, n in enumerate(sizes):
        X = opt.ask(n)
        asks.append(X)
        order = np.arange(n)[:: -1 if (k + offset) % 2 else 1]
        v = sphere(X[order])
        if k == 1:
            v[0] = np.nan  # non-finite values are part of the replayed log
        opt.tell(X[order], v)
    return asks


SIZES = [5, 7, 1, 12, 3, 9, 4]


@pytest.mark.parametrize("space", sorted(SPACES))
@pytest.mark.parametrize("method", METHODS)
def test_same_seed_same_asks(method: str, space: str) -> None:
    runs = [drive(make_optimizer(method, SPACES[space], seed=s, **SMALL[method]), SIZES)
            for s in (3, 3, 4)]
    a, b, c = (np.concatenate(r) for r in runs)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.all(np.isfinite(a))
    sp = SPACES[space]
    if sp.bounded:
        assert np.all(a >= sp.lower) and np.all(a <= sp.upper)


def to_json_state(state: dict[str, Any]) -> dict[str, Any]:
    safe = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in state.items()}
    loaded: dict[str, Any] = json.loads(json.dumps(safe))
    return loaded


@pytest.mark.parametrize("space", sorted(SPACES))
@pytest.mark.parametrize("method", METHODS)
def test_checkpoint_resume_is_exact(method: str, space: str) -> None:
    sp = SPACES[space]
    ref = make_optimizer(method, sp, seed=11, **SMALL[method])
    part = make_optimizer(method, sp, seed=11, **SMALL[method])
    drive(ref, SIZES)
    drive(part, SIZES)
    # Mid-generation: some asked points are still pending, and one unasked point is told.
    for o in (ref, part):
        X = o.ask(6)
        o.tell(X[:2], sphere(X[:2]))
        o.tell(np.full((1, sp.dim), 0.5), [np.inf])
    assert part.n_pending == 4
    resumed = [Optimizer.from_state_dict(part.state_dict()),
               Optimizer.from_state_dict(to_json_state(part.state_dict()))]
    for r in resumed:
        assert type(r) is type(ref)
        assert r.n_pending == 4 and r.n_told == ref.n_told
    tail = [ref, *resumed]
    outs = [drive(o, [4, 8, 13, 2], offset=1) for o in tail]
    for out in outs[1:]:
        for x, y in zip(outs[0], out, strict=True):
            np.testing.assert_array_equal(x, y)
    for r in resumed:
        assert r.best_value == ref.best_value
        np.testing.assert_array_equal(r.store.X, ref.store.X)


@pytest.mark.parametrize("method", METHODS)
def test_beats_random_search_with_twice_the_budget(method: str) -> None:
    """Median best Ackley-5D value at 300 evaluations against random search at 600."""
    task = make_task("ackley", dim=5)
    seeds = range(5)

    def run(m: str, budget: int, seed: int) -> float:
        return float(lap3.minimize(task, task.space, budget=budget, method=m, seed=seed,
                                   vectorized=True).fun)

    mine = np.median([run(method, 300, s) for s in seeds])
    rand = np.median([run("random", 600, s) for s in seeds])
    assert mine < rand


@pytest.mark.parametrize("method", METHODS)
def test_non_finite_values_rank_worst(method: str) -> None:
    sp = Space.box(-1.0, 1.0, dim=3)
    opt = make_optimizer(method, sp, seed=0, **SMALL[method])
    rng = np.random.default_rng(0)
    for k in range(15):
        X = opt.ask(opt.batch_hint)
        v = sphere(X)
        v[rng.random(len(v)) < 0.5] = np.nan
        v[rng.random(len(v)) < 0.2] = np.inf
        if k == 3:
            v[0] = -np.inf
        opt.tell(X, v)
        assert np.all(np.isfinite(opt.ask(2)))
    assert opt.best_value == -np.inf
    opt.tell(opt.ask(3), [np.nan, np.nan, np.nan])
    assert np.all(np.isfinite(opt.ask(5)))


def test_cem_nan_never_elite_across_batches() -> None:
    # NaN told in an early batch must still rank below larger finite values told later.
    opt = CEM(Space.box(-10.0, 10.0, dim=2), seed=1, popsize=10, elite_frac=0.2)
    X = opt.ask(10)
    opt.tell(X[:3], [np.nan, np.inf, 1.0])
    opt.tell(X[3:], np.arange(7) + 100.0)  # X[3] (100) is the second best
    assert opt.n_generations == 1
    np.testing.assert_allclose(opt.mean, X[[2, 3]].mean(axis=0))
    np.testing.assert_allclose(opt.std, np.maximum(X[[2, 3]].std(axis=0), 1e-6))


def test_cem_generation_bookkeeping() -> None:
    sp = Space.gaussian(np.zeros(3), 1.0)
    opt = CEM(sp, seed=0, popsize=20, sigma=4.0, alpha=0.5)
    assert opt.batch_hint == 20 and opt.config.n_elite == 2
    np.testing.assert_array_equal(opt.std, np.full(3, 4.0))
    X = opt.ask(25)  # a whole generation and 5 of the next
    opt.tell(np.ones((2, 3)), [-1e9, -1e9])  # never asked: stored, not used
    opt.tell(X[:19], sphere(X[:19]))
    assert opt.n_generations == 0
    opt.tell(X[20:], sphere(X[20:]))
    assert opt.n_generations == 0
    opt.tell(X[19], float(sphere(X[19])[0]))
    assert opt.n_generations == 1
    elites = X[:20][np.argsort(sphere(X[:20]), kind="stable")[:2]]
    np.testing.assert_allclose(opt.mean, 0.5 * elites.mean(axis=0))
    assert opt.best_value == -1e9


def test_cem_fixed_sigma_variant() -> None:
    opt = CEM(Space.box(-1.0, 1.0, dim=2), seed=0, popsize=10, sigma=0.5, fit_std=False)
    X = opt.ask(10)
    opt.tell(X, sphere(X))
    np.testing.assert_array_equal(opt.std, [0.5, 0.5])


def test_cmaes_restarts_run_past_a_stop() -> None:
    sp = Space.box(-3.0, 3.0, dim=2)
    opt = CMAES(sp, seed=0, restarts=True)
    base = opt.batch_hint
    first = opt.stream
    while opt.n_restarts == 0 and opt.n_told < 5000:
        X = opt.ask(opt.batch_hint)
        opt.tell(X, sphere(X))
    assert opt.n_restarts == 1 and first.stopped()
    assert opt.batch_hint == 2 * base
    X = opt.ask(3)
    assert not np.allclose(X, first.mean, atol=1e-3)  # a new run from a random point
    opt.tell(X, sphere(X))
    copy = Optimizer.from_state_dict(to_json_state(opt.state_dict()))
    assert isinstance(copy, CMAES) and copy.n_restarts == 1
    for o in (opt, copy):
        while o.stream.n_generations < 3:
            X = o.ask(o.batch_hint)
            o.tell(X, sphere(X))
        assert o.n_restarts == 1
    np.testing.assert_array_equal(opt.ask(7), copy.ask(7))
    assert opt.best_value < 1e-12
    # Without restarts the stopped run keeps proposing (finite) points.
    still = CMAES(sp, seed=0)
    while not still.stream.stopped():
        X = still.ask(still.batch_hint)
        still.tell(X, sphere(X))
    assert np.all(np.isfinite(still.ask(10))) and still.n_restarts == 0


def test_cmaes_sigma_and_popsize_options() -> None:
    sp = Space.gaussian(np.zeros(5), 3.0)
    assert CMAES(sp, seed=0).batch_hint == 4 + int(3 * np.log(5))
    opt = CMAES(sp, seed=0, sigma=8.0, popsize=30)
    assert opt.batch_hint == 30 and opt.stream.sigma == 8.0
    X = opt.ask(31)
    opt.tell(np.zeros((1, 5)), [0.0])  # never asked
    opt.tell(X[:30], sphere(X[:30]))
    assert opt.stream.n_generations == 1


@pytest.mark.parametrize("dim,batch,expected", [(32, 20, 20), (432, 20, 20), (32, 5, 15),
                                                 (10, 1, 10), (5, 100, 100), (432, 8, 24)])
def test_batch_popsize_is_the_multiple_of_the_batch_nearest_pycmas_default(dim, batch, expected):
    import cma

    from lap3.samplers.cmaes import batch_popsize

    default = cma.CMAEvolutionStrategy(np.zeros(dim), 1.0, {"verbose": -9}).popsize  # oracle
    assert batch_popsize(dim, batch) == expected
    assert expected % batch == 0 and (expected == batch or abs(expected - default) <= batch / 2)
    assert batch_popsize(dim, batch, popsize=7) == 7


def test_cmaes_fits_its_population_to_the_batch_so_each_batch_is_one_generation() -> None:
    sp = Space.gaussian(np.zeros(32), 1.0)
    opt = CMAES(sp, seed=0)
    assert opt.batch_hint == 14  # pycma's default, until the first ask says otherwise
    for k in range(4):  # each batch is one whole generation, told before the next is drawn
        X = opt.ask(20)
        opt.tell(X, sphere(X))
        assert opt.stream.popsize == 20 and opt.stream.n_generations == k + 1
    fixed = CMAES(sp, seed=0, popsize=14)  # an explicit population is kept
    X = fixed.ask(20)
    fixed.tell(X, sphere(X))
    assert fixed.stream.popsize == 14 and fixed.stream.n_generations == 1
    for n_init in (20, 30):  # 30: the second ask is 10 initial points and 10 proposals
        lap = make_optimizer("lap3", sp, seed=0, n_init=n_init, persist=True)
        for _ in range(3):
            X = lap.ask(20)
            lap.tell(X, sphere(X))
        # no run is sized to a share of a batch: each is the batch's population
        assert {s.cma.popsize for s in lap.sampler.streams.values()} == {20}


@pytest.mark.parametrize("dim", [3, 30])
def test_voo_local_samples_lie_in_the_best_cell(dim: int) -> None:
    rng = np.random.default_rng(dim)
    sp = Space.box(-1.0, 1.0, dim=dim)
    opt = VOO(sp, seed=0, exploration=0.0)
    # Points clustered around the best and a duplicate of the best exercise every test path.
    P = np.concatenate([sp.sample_uniform(rng, 300), 0.01 * rng.standard_normal((300, dim))])
    v = np.sum(P**2, axis=1)
    b = int(np.argmin(v))
    P, v = np.concatenate([P, P[b : b + 1]]), np.append(v, v[b])
    opt.tell(P, v)
    best = P[b]
    opt.ask(1)  # sorts the told points by distance to the best
    # More points near the best, told after the sort (the "recent" block of the cache).
    Q = best + 0.01 * rng.standard_normal((100, dim))
    opt.tell(Q, v[b] + 1.0 + np.sum(Q**2, axis=1))
    P = np.concatenate([P, Q])
    opt.n_local = 0
    X = opt.ask(40)
    d_best = ((X - best) ** 2).sum(axis=1)
    d_all = ((X[:, None, :] - P[None]) ** 2).sum(axis=2).min(axis=1)
    inside = d_best <= d_all
    assert opt.n_local == 40
    assert inside.sum() == 40 - opt.n_fallback and opt.n_fallback == 0
    assert len({x.tobytes() for x in X}) == 40


def test_voo_exploration_extremes() -> None:
    sp = Space.box(0.0, 1.0, dim=2)
    opt = VOO(sp, seed=0, exploration=1.0)
    opt.tell(opt.ask(10), np.arange(10.0))
    opt.ask(20)
    assert opt.n_local == 0
    with pytest.raises(ValueError, match="exploration"):
        make_optimizer("voo", sp, exploration=1.5)


@pytest.mark.parametrize(
    ("method", "options"),
    [("cem", {"popsize": 1}), ("cem", {"elite_frac": 0.0}), ("cem", {"sigma": -1.0}),
     ("cem", {"alpha": 1.0}), ("cmaes", {"popsize": 1}), ("cmaes", {"sigma": 0.0}),
     ("cmaes", {"restarts": "yes"}), ("voo", {"shrink": 1.0}), ("voo", {"max_tries": 0}),
     ("voo", {"local_sigma": np.inf}), ("cem", {"sigmaa": 1.0})],
)
def test_bad_options(method: str, options: dict[str, Any]) -> None:
    with pytest.raises(ValueError):
        make_optimizer(method, Space.box(0.0, 1.0, dim=2), **options)


@pytest.mark.parametrize("method", METHODS)
def test_minimize_loop_and_batch_hint(method: str) -> None:
    assert method in lap3.available_methods()
    res = lap3.minimize(sphere, (-5.0, 10.0), budget=64, method=method, seed=0, dim=3,
                        vectorized=True, batch_size=5, **SMALL[method])
    assert res.nfev == 64 and np.isfinite(res.fun)
    expected = {"cem": 12, "cmaes": 8, "voo": 1}[method]
    assert res.optimizer.batch_hint == expected
