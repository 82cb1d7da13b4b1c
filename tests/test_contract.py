"""Contract tests over every registered optimiser (ask/tell shape, determinism, resume, bad
input, fuzzed tell, and a statistical check against random search with twice the budget)."""

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import lap3
from lap3 import Optimizer, Space
from lap3.registry import available_methods, make_optimizer

from .conftest import ackley, sphere

METHODS = available_methods()
SMALL = {"lap3": {"n_init": 10, "repartition_every": 10, "leaf_size": 8},
         "lamcts": {"n_init": 10, "repartition_every": 10, "leaf_size": 8}}


def opt_for(method, space, seed=0):
    return make_optimizer(method, space, seed=seed, **SMALL.get(method, {}))


def run(opt: Optimizer, f, steps: int, q: int = 3):
    for _ in range(steps):
        X = opt.ask(q)
        opt.tell(X, f(X))
    return opt


@pytest.fixture(params=[Space.box(-5, 5, dim=4), Space.gaussian(np.zeros(4), 2.0)],
                ids=["box", "gaussian"])
def space(request):
    return request.param


@pytest.mark.parametrize("method", METHODS)
def test_ask_shape_and_bounds(method, space):
    opt = opt_for(method, space)
    for q in (1, 5, 2):
        X = opt.ask(q)
        assert X.shape == (q, 4) and np.isfinite(X).all()
        if space.bounded:
            assert (X >= space.lower).all() and (X <= space.upper).all()
        opt.tell(X, sphere(X))
    assert opt.n_told == 8
    assert opt.best_value == pytest.approx(sphere(opt.best_x)[0])


@pytest.mark.parametrize("method", METHODS)
def test_same_seed_same_run_other_seed_differs(method, space):
    a = run(opt_for(method, space, 3), sphere, 15)
    b = run(opt_for(method, space, 3), sphere, 15)
    c = run(opt_for(method, space, 4), sphere, 15)
    assert np.array_equal(a.store.X, b.store.X)
    assert not np.array_equal(a.store.X, c.store.X)


@pytest.mark.parametrize("method", METHODS)
def test_resume_from_state_dict_is_bit_exact(method, space):
    ref = run(opt_for(method, space, 1), ackley, 30)
    half = run(opt_for(method, space, 1), ackley, 15)
    state = half.state_dict()
    # through JSON, as a user would store it
    blob = json.dumps({k: (v.tolist() if isinstance(v, np.ndarray) else v)
                       for k, v in state.items()})
    restored = Optimizer.from_state_dict(json.loads(blob))
    run(restored, ackley, 15)
    assert np.array_equal(restored.store.X, ref.store.X)
    assert restored.best_value == ref.best_value


@pytest.mark.parametrize("method", METHODS)
def test_checkpoint_with_pending_asks(method):
    space = Space.box(-1, 1, dim=3)
    a = run(opt_for(method, space, 5), sphere, 8)
    pending = a.ask(2)
    b = Optimizer.from_state_dict(a.state_dict())
    assert b.n_pending == 2
    a.tell(pending, sphere(pending))
    b.tell(pending, sphere(pending))
    assert np.array_equal(a.ask(3), b.ask(3))


def test_checkpoint_from_before_a_new_option_loads_with_its_default():
    space = Space.box(-1, 1, dim=3)
    a = run(opt_for("lap3", space, 2), sphere, 8)
    state = a.state_dict()
    del state["config"]["sampling_latent"]  # an option added after the checkpoint was written
    b = Optimizer.from_state_dict(state)
    assert np.array_equal(a.ask(3), b.ask(3))
    state["config"]["no_such_option"] = 1
    with pytest.raises(ValueError, match="unknown option"):
        opt_for("lap3", space, 2).load_state_dict(state)


@pytest.mark.parametrize("method", METHODS)
def test_nan_and_inf_values_rank_worst(method):
    space = Space.box(-5, 5, dim=3)
    opt = opt_for(method, space)
    for i in range(12):
        X = opt.ask(3)
        v = sphere(X)
        v[0] = np.nan
        v[1] = np.inf if i % 2 else -np.inf
        opt.tell(X, v)
    assert opt.n_told == 36
    assert np.isfinite(opt.ask(2)).all()
    if not np.isneginf(opt.store.values).any():
        assert np.isfinite(opt.best_value)


def test_minimize_reports_a_search_that_never_saw_a_finite_value():
    """An objective that only returns NaN (or only -inf) leaves nothing to rank: the result
    says so with success False, where one finite value among NaNs is a normal run."""
    for f, maximize in ((lambda x: float("nan"), False), (lambda x: -np.inf, False),
                        (lambda x: float("nan"), True)):
        run = lap3.maximize if maximize else lap3.minimize
        res = run(f, (-1, 1), dim=2, budget=30, method="random", seed=0)
        assert res.nfev == 30 and not res.success
        assert "no evaluation returned a finite value" in res.message
    res = lap3.minimize(lambda x: 1.0 if x[0] > 0.9 else float("nan"), (-1, 1), dim=2,
                        budget=60, method="random", seed=0)
    assert res.success and res.fun == 1.0 and res.message == "budget exhausted"


@pytest.mark.parametrize("method", METHODS)
def test_wrong_shapes_give_clear_errors(method):
    opt = opt_for(method, Space.box(-1, 1, dim=3))
    X = opt.ask(2)
    with pytest.raises(ValueError, match="values"):
        opt.tell(X, np.zeros(3))
    with pytest.raises(ValueError, match="X"):
        opt.tell(X[:, :2], np.zeros(2))
    with pytest.raises(ValueError, match="NaN"):
        opt.tell(np.full((1, 3), np.nan), [0.0])
    with pytest.raises(ValueError, match="n"):
        opt.ask(0)


@pytest.mark.parametrize("method", METHODS)
def test_fuzzed_tell(method):
    space = Space.box(-2, 2, dim=2)

    @settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(st.lists(st.tuples(st.integers(1, 4),
                              hnp.arrays(float, 4, elements=st.floats(allow_nan=True,
                                                                      allow_infinity=True,
                                                                      width=32))),
                    min_size=1, max_size=12))
    def check(batches):
        opt = opt_for(method, space)
        for q, vals in batches:
            X = opt.ask(q)
            opt.tell(X, vals[:q])
        assert opt.n_told == sum(q for q, _ in batches)
        nxt = opt.ask(2)
        assert nxt.shape == (2, 2) and np.isfinite(nxt).all()

    check()


@pytest.mark.parametrize("method", [m for m in METHODS if m != "random"])
def test_beats_random_search_with_twice_the_budget(method):
    """Median over seeds of best Ackley-5D value at budget N vs random search at 2N."""
    space = Space.box(-5, 10, dim=5)
    N = 400
    ours, rs = [], []
    for seed in range(5):
        ours.append(lap3.minimize(ackley, space, N, method=method, seed=seed, vectorized=True).fun)
        rs.append(lap3.minimize(ackley, space, 2 * N, method="random", seed=100 + seed,
                                vectorized=True).fun)
    assert np.median(ours) < np.median(rs)
