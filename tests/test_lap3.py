"""LaP3-specific behaviour: features latent, ablations, region restriction, minimize API."""

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import lap3
from lap3 import Space
from lap3.registry import make_optimizer

from .conftest import ackley, sphere
from .paired import ACTIVE, BUDGET, PAIRED, assert_beats, best_values, random_search_2x

SMALL = {"n_init": 10, "repartition_every": 10, "leaf_size": 8}


@pytest.fixture(scope="module")
def random_search_twice():
    return random_search_2x()


@pytest.mark.parametrize("opts", [
    pytest.param(None, id="defaults"),
    {},
    {"node_value": "mean"},
    {"latent": "x"},
    {"descend": False},
    {"cp": 0.0},
    {"ucb": "sqrt"},
    {"persist": True},
    {"sampler": "uniform"},
    pytest.param({"latent": "pca", "latent_dim": 2}, marks=pytest.mark.xfail(
        strict=True, raises=AssertionError,
        reason="a 2-component PCA of x in 5-D (fresh CMA-ES, Cp 0.5) beats random search with "
               "twice the budget on only 15 of 20 paired seeds (median ratio 0.76), short of "
               "the 16 required; with the defaults' persistent CMA-ES run it wins 19")),
    {"normalize": False, "cp": 1.0},
    {"standardize": False},
    {"tree_max_samples": 40},
])
def test_ablation_configs_run_and_improve(opts, random_search_twice):
    """The defaults, and every ablation of LaP3 with the tree steering (fresh CMA-ES per
    selection, Cp 0.5), beat random search given twice the budget on 20 paired seeds."""
    options = {} if opts is None else {**ACTIVE, **opts}
    assert_beats(best_values("lap3", BUDGET, **PAIRED, **options), random_search_twice)


def test_partitions_on_features_when_given():
    def f(X):
        return sphere(X), np.c_[np.sin(X[:, :1]), X[:, 1:2] ** 2]

    opt = make_optimizer("lap3", Space.box(-3, 3, dim=3), seed=1, **SMALL)
    for _ in range(40):
        X = opt.ask(1)
        v, F = f(X)
        opt.tell(X, v, F)
    assert opt.tree is not None and opt.tree.Z.shape[1] == 2  # latent = the features
    with pytest.raises(ValueError, match="features"):
        X = opt.ask(1)
        opt.tell(X, sphere(X))  # features must come with every batch


def test_restrict_to_region_keeps_candidates_inside_leaf():
    opt = make_optimizer("lamcts", Space.box(-5, 5, dim=2), seed=3, **SMALL)
    inside = []
    for _ in range(60):
        X = opt.ask(1)
        if opt.tree is not None and opt.last_path:
            leaf = opt.last_path[-1]
            inside.append(bool(opt.tree.contains(leaf, X)[0]))
        opt.tell(X, ackley(X))
    assert inside and np.mean(inside) > 0.9


def test_restrict_to_region_with_feature_latent_is_a_clear_error():
    opt = make_optimizer("lap3", Space.box(-1, 1, dim=2), seed=0, restrict_to_region=True,
                         persist=False, latent="features", **SMALL)
    with pytest.raises(ValueError, match="restrict_to_region"):
        for _ in range(12):
            X = opt.ask(1)
            opt.tell(X, sphere(X), X * 2)
    assert opt.n_told == 10  # the initial design went through; nothing was lost


def test_unknown_and_bad_options_name_the_problem():
    sp = Space.box(-1, 1, dim=2)
    with pytest.raises(ValueError, match=r"unknown option\(s\) bogus; valid: "):
        make_optimizer("lap3", sp, bogus=1)
    # a near miss is named (one unknown option); two unknown options get the list alone
    with pytest.raises(ValueError, match=r"leafsize \(did you mean 'leaf_size'\?\); valid"):
        make_optimizer("lap3", sp, leafsize=3)
    with pytest.raises(ValueError, match=r"unknown option\(s\) CP, leafsize; valid"):
        make_optimizer("lap3", sp, leafsize=3, CP=1)
    with pytest.raises(ValueError, match="leaf_size"):
        make_optimizer("lap3", sp, leaf_size=0)
    with pytest.raises(ValueError, match="node_value"):
        make_optimizer("lap3", sp, node_value="median")
    with pytest.raises(ValueError, match="unknown optimiser"):
        make_optimizer("nope", sp)


def test_minimize_scalar_batched_and_executor_agree():
    kw = dict(bounds=(-5, 5), dim=3, budget=60, method="lap3", seed=4, **SMALL)
    a = lap3.minimize(lambda x: float(sphere(x)[0]), **kw)
    b = lap3.minimize(sphere, vectorized=True, **kw)
    with ThreadPoolExecutor(2) as ex:
        c = lap3.minimize(lambda x: float(sphere(x)[0]), executor=ex, **kw)
        d = lap3.minimize(sphere, vectorized=True, executor=ex, batch_size=5, chunk_size=2, **kw)
        e = lap3.minimize(sphere, vectorized=True, batch_size=5, **kw)
    assert a.fun == b.fun == c.fun
    assert np.array_equal(a.history.X, c.history.X)
    assert np.array_equal(d.history.X, e.history.X) and d.fun == e.fun
    with pytest.raises(ValueError, match="chunk_size"):
        lap3.minimize(sphere, vectorized=True, chunk_size=0, **kw)


def test_maximize_reports_in_reward_sign():
    res = lap3.maximize(lambda X: -sphere(X), (-2, 2), 80, method="cmaes", seed=0, dim=2,
                        vectorized=True)
    assert res.fun <= 0 and res.fun == res.history.values.max()
    assert np.all(np.diff(res.history.best_so_far) >= 0)


def test_unbounded_space_with_prior():
    res = lap3.minimize(lambda X: sphere(X - 3.0), x0=np.zeros(5), sigma0=2.0, budget=200,
                        method="lap3", seed=0, vectorized=True, **SMALL)
    assert res.fun < 5.0


def test_objective_failure_keeps_results():
    calls = {"n": 0}

    def f(X):
        calls["n"] += 1
        if calls["n"] > 3:
            raise RuntimeError("simulator crashed")
        return sphere(X)

    with pytest.raises(lap3.ObjectiveError) as ei:
        lap3.minimize(f, (-1, 1), 100, method="random", seed=0, dim=2, vectorized=True,
                      batch_size=5)
    assert ei.value.result.nfev == 15


@pytest.mark.parametrize("bad, match", [
    (dict(budget=0), "budget"),
    (dict(bounds=(1, -1)), "lower"),
    (dict(bounds=[(0, 1), (0, np.nan)], dim=None), "finite"),
    (dict(bounds=None), "bounds"),
    (dict(batch_size=0), "batch_size"),
])
def test_minimize_bad_input(bad, match):
    kw = dict(bounds=(-1, 1), dim=2, budget=10, method="random", seed=0, vectorized=True)
    kw.update(bad)
    with pytest.raises(ValueError, match=match):
        lap3.minimize(sphere, **kw)


def test_objective_wrong_shape_is_reported():
    with pytest.raises(lap3.ObjectiveError, match="expected 4 values"):
        lap3.minimize(lambda X: np.zeros(3), (-1, 1), 10, method="random", seed=0, dim=2,
                      vectorized=True, batch_size=4)


def test_exploration_does_not_thrash_cma_runs():
    """Visits to leaves without a run use one-shot warm-start draws; runs are created rarely."""
    opt = make_optimizer("lap3", Space.box(-5, 10, dim=5), seed=0, cp=0.2)
    for _ in range(600):
        X = opt.ask(1)
        opt.tell(X, ackley(X))
    assert 1 <= opt.sampler._next_id <= 15
    assert len(opt.sampler.streams) <= opt.config.max_streams


def test_checkpoint_file_round_trip(tmp_path):
    sp = Space.box(-5, 10, dim=3)
    ref = make_optimizer("lap3", sp, seed=9, **SMALL)
    half = make_optimizer("lap3", sp, seed=9, **SMALL)
    for opt, steps in ((ref, 40), (half, 20)):
        for _ in range(steps):
            X = opt.ask(2)
            opt.tell(X, ackley(X), X[:, :1] ** 2)
    path = lap3.save_checkpoint(half, tmp_path / "run")
    resumed = lap3.load_checkpoint(path)
    for _ in range(20):
        X = resumed.ask(2)
        resumed.tell(X, ackley(X), X[:, :1] ** 2)
    assert np.array_equal(resumed.store.X, ref.store.X)
    (tmp_path / "junk.npz").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="checkpoint"):
        lap3.load_checkpoint(tmp_path / "junk.npz")


def test_minimize_with_instance_rejects_ignored_arguments():
    opt = make_optimizer("random", Space.box(-1, 1, dim=2), seed=0)
    with pytest.raises(ValueError, match="seed"):
        lap3.minimize(sphere, budget=5, method=opt, seed=3, vectorized=True)
    res = lap3.minimize(sphere, budget=5, method=opt, vectorized=True)
    assert res.nfev == 5
