"""Robustness of the public API: every misuse gives a clear error naming the argument, and valid
but extreme input (huge boxes, values near 1e308, 1-D boxes, float32 round trips) works."""

from __future__ import annotations

import dataclasses
import inspect
import json
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from scipy.optimize import Bounds

import lap3
from lap3 import ObjectiveError, Optimizer, Space
from lap3.planning.planner import Planner
from lap3.registry import available_methods, make_optimizer
from lap3.space import as_space

from .conftest import sphere

METHODS = available_methods()
SMALL = {"lap3": {"n_init": 10, "repartition_every": 10, "leaf_size": 8},
         "lamcts": {"n_init": 10, "repartition_every": 10, "leaf_size": 8}}


def opt_for(method: str, space: Space, seed: int = 0) -> Optimizer:
    return make_optimizer(method, space, seed=seed, **SMALL.get(method, {}))


def run(opt: Optimizer, f, steps: int, q: int = 3) -> Optimizer:
    for _ in range(steps):
        X = opt.ask(q)
        opt.tell(X, f(X))
    return opt


# -- 1. bounds ----------------------------------------------------------------------------------
def test_bounds_as_lower_and_upper_vectors():
    lo, hi = np.full(20, -1.0), np.linspace(1.0, 3.0, 20)
    res = lap3.minimize(sphere, bounds=(lo, hi), budget=20, method="random", seed=0,
                        vectorized=True)
    assert res.success and res.x.shape == (20,)
    sp = res.optimizer.space
    assert np.array_equal(sp.lower, lo) and np.array_equal(sp.upper, hi)
    assert as_space((list(lo), list(hi)), dim=20) == sp
    with pytest.raises(ValueError, match="length 20 given but dim=3"):
        as_space((lo, hi), dim=3)
    mixed = as_space((np.zeros(3), 1.0))  # a scalar side is broadcast
    assert np.array_equal(mixed.upper, np.ones(3)) and mixed.dim == 3


def test_existing_bounds_forms_still_work():
    box = Space.box([-1, -2, -3], [1, 2, 3])
    assert as_space((-1, 1), dim=3) == Space.box(-1, 1, dim=3)
    assert as_space([[-1, 1], [-2, 2], [-3, 3]]) == box
    assert as_space(Bounds([-1, -2, -3], [1, 2, 3])) == box
    assert as_space(box) is box
    assert as_space(None, x0=[0.0, 1.0], sigma0=2.0) == Space.gaussian([0.0, 1.0], 2.0)


def test_two_by_two_bounds_are_pairs_per_dimension():
    sp = as_space([[0.0, 1.0], [2.0, 3.0]])  # both readings valid: pairs per dimension win
    assert sp.lower.tolist() == [0.0, 2.0] and sp.upper.tolist() == [1.0, 3.0]
    # As pairs, [[-1, -2], [1, 2]] is invalid; the error says how to pass 2-D vectors.
    with pytest.raises(ValueError, match="pairs per dimension.*Bounds"):
        as_space(np.array([[-1.0, -2.0], [1.0, 2.0]]))
    sp = as_space(Bounds([-1.0, -2.0], [1.0, 2.0]))
    assert sp.lower.tolist() == [-1.0, -2.0] and sp.upper.tolist() == [1.0, 2.0]


def test_bad_bounds_name_the_argument():
    with pytest.raises(ValueError, match="bounds: expected"):
        as_space(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="dim: expected an integer >= 1, got -2"):
        lap3.minimize(sphere, bounds=(-1, 1), dim=-2, budget=5, method="random")
    with pytest.raises(TypeError, match="dim: expected an integer"):
        as_space((-1, 1), dim=2.5)
    with pytest.raises(TypeError, match="sigma0: expected a finite positive number, got 'abc'"):
        lap3.minimize(sphere, bounds=(-1, 1), dim=2, budget=5, method="random", sigma0="abc")
    with pytest.raises(TypeError, match="sigma0"):
        lap3.minimize(sphere, x0=[0, 0], budget=5, method="random", sigma0="abc")
    with pytest.raises(ValueError, match="x0: must be finite"):
        as_space((-1, 1), dim=2, x0=[np.nan, 0.0])
    with pytest.raises(ValueError, match="x0: expected shape"):
        as_space((-1, 1), dim=2, x0=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="overflows"):
        Space.box(-1.5e308, 1.5e308, dim=2)


# -- 2. public signature ------------------------------------------------------------------------
def test_minimize_has_no_private_parameter_and_lap3config_is_exported():
    for fn in (lap3.minimize, lap3.maximize):
        assert not [p for p in inspect.signature(fn).parameters if p.startswith("_")]
    res = lap3.maximize(lambda x: -float(x @ x), (-1, 1), 30, method="random", seed=0, dim=2)
    assert res.fun == pytest.approx(np.max(res.history.values)) and res.fun <= 0
    from lap3.optimizers.lap3 import LaP3Config

    assert "LaP3Config" in lap3.__all__ and lap3.LaP3Config is LaP3Config
    res = lap3.minimize(sphere, (-1, 1), 30, dim=2, seed=0, vectorized=True,
                        **vars(lap3.LaP3Config(n_init=10)))
    assert res.nfev == 30


# -- 3. objectives returning None / complex ------------------------------------------------------
NONE_RUNS = {
    "scalar": {},
    "vectorized": {"vectorized": True},
    "executor": {"executor": "threads"},
    "executor-vectorized": {"executor": "threads", "vectorized": True, "chunk_size": 2},
    "asynchronous": {"executor": "threads", "asynchronous": True, "batch_size": 2},
}


@pytest.mark.parametrize("how", sorted(NONE_RUNS))
def test_objective_returning_none_is_an_objective_error(how):
    kw = dict(NONE_RUNS[how])
    calls = []

    def f(x):
        calls.append(1)
        return None if len(calls) > 3 else (sphere(x) if kw.get("vectorized") else float(x @ x))

    with ThreadPoolExecutor(2) as pool:
        if kw.get("executor"):
            kw["executor"] = pool
        with pytest.raises(ObjectiveError, match="returned None") as info:
            lap3.minimize(f, (-1, 1), 50, method="random", seed=0, dim=2, **kw)
    res = info.value.result
    assert not res.success and np.isfinite(res.history.values).all()


def test_objective_returning_none_in_pairs_or_arrays():
    with pytest.raises(ObjectiveError, match="None"):
        lap3.minimize(lambda x: (None, np.ones(2)), (-1, 1), 5, method="random", dim=2)
    with pytest.raises(ObjectiveError, match="contains None"):
        lap3.minimize(lambda X: np.array([1.0] + [None] * (len(X) - 1), dtype=object),
                      (-1, 1), 6, method="random", dim=2, vectorized=True, batch_size=3)
    with pytest.raises(ObjectiveError, match="complex"):
        lap3.minimize(lambda x: 1 + 2j, (-1, 1), 5, method="random", dim=2)
    with pytest.raises(ObjectiveError, match="complex"):
        lap3.minimize(lambda X: np.ones(len(X)) * 1j, (-1, 1), 5, method="random", dim=2,
                      vectorized=True)


def test_planner_evaluate_returning_none_is_an_objective_error():
    planner = Planner("random", horizon=2, action_dim=1, budget=10, sigma0=1.0,
                      evaluate=lambda s, A: None)
    with pytest.raises(ObjectiveError, match="returned None"):
        planner.plan(None)
    planner = Planner("random", horizon=2, action_dim=1, budget=10, sigma0=1.0,
                      evaluate=lambda s, A: None)
    with pytest.raises(ObjectiveError, match="returned None"):
        planner.plan(None, warm_start=np.zeros((2, 1)))


def test_tell_refuses_none_complex_and_text():
    opt = make_optimizer("random", Space.box(-1, 1, dim=2), seed=0)
    X = opt.ask(2)
    with pytest.raises(TypeError, match="values: got None"):
        opt.tell(X, None)
    with pytest.raises(TypeError, match="values: contains None at position 1"):
        opt.tell(X, np.array([1.0, None], dtype=object))
    with pytest.raises(TypeError, match="values: complex"):
        opt.tell(X, np.array([1.0, 1j]))
    with pytest.raises(TypeError, match="values: expected numbers"):
        opt.tell(X, ["1.0", "2.0"])
    with pytest.raises(TypeError, match="features: contains None"):
        opt.tell(X, [1.0, 2.0], np.array([[1.0], [None]], dtype=object))
    assert opt.n_told == 0 and opt.n_pending == 2  # nothing was consumed
    opt.tell(X, np.array([1.0, 2.0], dtype=object))  # numeric objects are fine
    assert opt.n_told == 2 and opt.n_pending == 0


# -- 4. float32 round trips ----------------------------------------------------------------------
def _ask_tell(method: str, dtype, budget: int, seed: int = 0):
    opt = make_optimizer(method, Space.box(-5, 5, dim=10), seed=seed)
    while opt.n_told < budget:
        X = opt.ask(10)
        Xt = X.astype(dtype)
        opt.tell(Xt, sphere(np.asarray(Xt, dtype=float)))
    return opt


@pytest.mark.parametrize("method", ["cmaes", "lap3"])
def test_float32_round_trip_learns_like_float64(method):
    ref = _ask_tell(method, np.float64, 300)
    f32 = _ask_tell(method, np.float32, 300)
    assert f32.n_pending == 0  # every told row matched its ask
    assert f32.best_value < 3.0 * ref.best_value + 1e-9
    assert ref.best_value < 0.5  # both actually learned (random search: ~10)


def test_tolerant_matching_prefers_exact_rows_and_replays_exactly():
    opt = make_optimizer("cmaes", Space.box(-5, 5, dim=3), seed=1)
    X = opt.ask(4)
    # Row 0 (rounded) is told after row 1 (exact); a far point is not an ask.
    told = np.vstack([X[1], X[0].astype(np.float32), [4.9, 4.9, 4.9]])
    opt.tell(told, sphere(told))
    assert opt.n_pending == 2
    opt.tell(X[2:].astype(np.float32), sphere(X[2:]))
    assert opt.n_pending == 0
    run(opt, lambda Z: sphere(Z.astype(np.float32)), 10, q=3)
    twin = Optimizer.from_state_dict(opt.state_dict())
    assert np.array_equal(twin.ask(5), opt.ask(5))


# -- 5. huge boxes, edited checkpoints ------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
def test_huge_box_asks_are_finite(method):
    opt = opt_for(method, Space.box(-1e200, 1e200, dim=2))
    with np.errstate(over="ignore"):  # VOO's squared distances overflow harmlessly
        for _ in range(25):
            X = opt.ask(3)
            assert np.isfinite(X).all(), method
            opt.tell(X, sphere(X / 1e200))
    assert opt.best_value < 1.0


@pytest.mark.parametrize("edit", [{"sigma0": float("nan")}, {"sigma0": -1.0},
                                  {"x0": [float("nan"), 0.0]}, {"x0": [0.0]},
                                  {"lower": [1.0, 1.0]}])
def test_checkpoint_with_an_invalid_space_is_refused(edit):
    opt = run(opt_for("cmaes", Space.box(-1, 1, dim=2)), sphere, 3)
    state = json.loads(json.dumps({k: (v.tolist() if isinstance(v, np.ndarray) else v)
                                   for k, v in opt.state_dict().items()}))
    state["space"].update(edit)
    with pytest.raises(ValueError, match="space"):
        Optimizer.from_state_dict(state)
    with pytest.raises(ValueError, match="space"):
        opt_for("cmaes", Space.box(-1, 1, dim=2)).load_state_dict(state)


@pytest.mark.parametrize("method,options", [("cmaes", {"sigma": float("nan")}),
                                            ("cmaes", {"sigma": "abc"}),
                                            ("cem", {"sigma": float("inf")}),
                                            ("mppi", {"sigma": 0.0})])
def test_bad_step_sizes_are_refused(method, options):
    with pytest.raises(ValueError, match="sigma"):
        make_optimizer(method, Space.box(-1, 1, dim=2), **options)


# -- 6. valid input that crashed inside dependencies ---------------------------------------------
@pytest.mark.parametrize("method,budget", [("cmaes", 300), ("lap3", 150)])
def test_one_dimensional_box_with_a_noisy_objective(method, budget):
    # pycma 4.x fails on seeds 0, 1, 3 (cmaes) and 3, 5 (lap3) with "not yet initialized
    # (dimension needed)" when the step size outgrows a third of the 1-D box.
    for seed in range(8):
        rng = np.random.default_rng(seed)
        res = lap3.minimize(lambda x, rng=rng: float(abs(x[0]) + rng.standard_normal()),
                            (-1, 1), budget, method=method, seed=seed, dim=1)
        assert res.success and res.nfev == budget and -1 <= res.x[0] <= 1
        stds = [s.cma.es.stds[0] for s in res.optimizer.sampler.streams.values()] \
            if method == "lap3" else [res.optimizer.stream.es.stds[0]]
        assert max(stds, default=0.0) <= 2.0 / 3.0 * (1 + 1e-9)  # pycma's cap, kept in 1-D


@pytest.mark.parametrize("method", ["lap3", "lamcts", "cmaes", "cem"])
def test_values_near_the_float_limit(method):
    def f(x):
        return 1e308 if x[0] > 0 else (-1e308 if x[1] > 0.9 else float(x @ x))

    with np.errstate(over="ignore"):
        res = lap3.minimize(f, (-1, 1), 120, method=method, seed=0, dim=3, **SMALL.get(method, {}))
    assert res.success and res.fun <= 3.0


def test_zero_width_and_constant_features():
    for feats in (np.zeros(0), np.ones(3)):
        res = lap3.minimize(lambda x, feats=feats: (float(x @ x), feats), (-1, 1), 80,
                            seed=0, dim=3, **SMALL["lap3"])
        assert res.success and res.nfev == 80


# -- 7. bad features mid-run keep the partial result ---------------------------------------------
@pytest.mark.parametrize("bad,match", [(np.array([np.nan, 1.0]), "NaN"),
                                       (np.ones(3), "expected 2 features"),
                                       (None, "earlier batches had features")])
def test_bad_features_mid_run_are_objective_errors_with_the_partial_result(bad, match):
    calls = []

    def f(x):
        calls.append(1)
        if len(calls) > 7:
            return float(x @ x) if bad is None else (float(x @ x), bad)
        return float(x @ x), x[:2] * 2

    with pytest.raises(ObjectiveError, match=match) as info:
        lap3.minimize(f, (-1, 1), 30, method="random", seed=0, dim=3, batch_size=1)
    res = info.value.result
    assert res.nfev == 7 and res.history.X.shape == (7, 3) and not res.success


# -- 8. untrusted checkpoints --------------------------------------------------------------------
def _state(method: str = "cmaes"):
    return run(opt_for(method, Space.box(-1, 1, dim=2)), sphere, 4).state_dict()


@pytest.mark.parametrize("count", [10**12, 10**9, 1_000_001])
def test_checkpoint_asking_for_too_many_points_is_refused_at_once(count):
    state = _state()
    state["events"].append(["a", count])
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match="at most"):
        Optimizer.from_state_dict(state)
    assert time.perf_counter() - t0 < 5


@pytest.mark.parametrize("edit,match", [
    (lambda s: s.update(version=2), "version"),
    (lambda s: s.update(version="1"), "version"),
    (lambda s: s.update(extra=1), "unknown keys"),
    (lambda s: s.pop("events"), "missing keys"),
    (lambda s: s["events"].append(["x", 1]), "event"),
    (lambda s: s["events"].append(["t", 0]), "event"),
    (lambda s: s["events"].append(["a", -3]), "event"),
    (lambda s: s["events"].append(["a", 2.5]), "event"),
    (lambda s: s["events"].append(["t", 1]), "X must have shape"),
    (lambda s: s.update(X=s["X"][:-1]), "X must have shape"),
    (lambda s: s.update(X=s["X"][:, :1]), "X must have shape"),
    (lambda s: s.update(values=s["values"][:-1]), "values must have shape"),
    (lambda s: s["X"].__setitem__((0, 0), np.nan), "NaN"),
    (lambda s: s.update(features=np.ones((5, 2))), "features must have shape"),
    (lambda s: s.update(entropy="not a number"), "entropy"),
    (lambda s: s.update(entropy="-4"), "entropy"),
    (lambda s: s.update(config=[1]), "config"),
    (lambda s: s["config"].update(sigma="abc"), "sigma"),
    (lambda s: s.update(space={"lower": None}), "space"),
])
def test_edited_checkpoints_are_refused(edit, match):
    state = _state()
    edit(state)
    with pytest.raises(ValueError, match=match):
        Optimizer.from_state_dict(state)


def test_failed_load_leaves_the_optimiser_unchanged():
    opt = run(opt_for("cmaes", Space.box(-1, 1, dim=2)), sphere, 4)
    before = opt.state_dict()
    bad = _state()
    bad["events"].append(["x", 1])
    with pytest.raises(ValueError):
        opt.load_state_dict(bad)
    after = opt.state_dict()
    assert after["events"] == before["events"] and np.array_equal(after["X"], before["X"])


@pytest.mark.parametrize("content", [b"", b"PK\x03\x04 truncated", b"not a zip at all"])
def test_unreadable_checkpoint_files_name_the_file(tmp_path, content):
    path = tmp_path / "ckpt.npz"
    path.write_bytes(content)
    with pytest.raises(ValueError, match="ckpt.npz"):
        lap3.load_checkpoint(path)


def test_truncated_and_foreign_checkpoint_files(tmp_path):
    opt = run(opt_for("lap3", Space.box(-1, 1, dim=2)), sphere, 6)
    good = lap3.save_checkpoint(opt, tmp_path / "good.npz")
    blob = good.read_bytes()
    (tmp_path / "cut.npz").write_bytes(blob[: len(blob) // 2])
    with pytest.raises(ValueError, match="cut.npz"):
        lap3.load_checkpoint(tmp_path / "cut.npz")
    np.save(tmp_path / "array.npy", np.zeros(3))
    with pytest.raises(ValueError, match="array.npy"):
        lap3.load_checkpoint(tmp_path / "array.npy")
    np.savez(tmp_path / "extra.npz", meta=np.array("{}"), other=np.zeros(2))
    with pytest.raises(ValueError, match="extra.npz.*unexpected"):
        lap3.load_checkpoint(tmp_path / "extra.npz")
    np.savez(tmp_path / "list.npz", meta=np.array("[1, 2]"))
    with pytest.raises(ValueError, match="list.npz"):
        lap3.load_checkpoint(tmp_path / "list.npz")
    resumed = lap3.load_checkpoint(good)  # the intact file still resumes exactly
    assert np.array_equal(resumed.ask(4), opt.ask(4))


# -- 9. boundary validation ----------------------------------------------------------------------
def test_method_none_is_a_type_error_naming_method():
    with pytest.raises(TypeError, match="method"):
        lap3.minimize(sphere, (-1, 1), 5, method=None, dim=2)


@pytest.mark.parametrize("method", METHODS)
def test_empty_tell_is_a_no_op_and_replays(method):
    opt = opt_for(method, Space.box(-1, 1, dim=2))
    X = opt.ask(3)
    opt.tell(np.empty((0, 2)), np.empty(0))
    opt.tell([], [])
    assert opt.n_told == 0 and opt.n_pending == 3
    with pytest.raises(ValueError, match="values"):
        opt.tell(np.empty((0, 2)), [1.0])
    opt.tell(X, sphere(X))
    twin = Optimizer.from_state_dict(opt.state_dict())
    assert np.array_equal(twin.ask(2), opt.ask(2))


def test_numpy_integers_are_accepted_wherever_ints_are():
    i = np.int64
    res = lap3.minimize(sphere, (-1, 1), i(30), dim=i(2), seed=i(0), vectorized=True,
                        batch_size=i(5), n_init=i(10), leaf_size=i(8), repartition_every=i(10),
                        popsize=i(6), top_k=np.int32(5))
    assert res.nfev == 30
    cfg = res.optimizer.config
    assert type(cfg.n_init) is int and type(cfg.popsize) is int
    assert res.optimizer.state_dict()["config"]["n_init"] == 10  # JSON-safe
    for method, opts in (("cmaes", {"popsize": i(4)}), ("cem", {"popsize": i(8)}),
                         ("icem", {"popsize": i(8), "horizon": i(2), "min_popsize": i(4)}),
                         ("mppi", {"popsize": i(8)}), ("voo", {"max_tries": i(5)}),
                         ("voot", {"max_tries": i(5), "action_dim": i(1)}),
                         ("randdoot", {"max_depth": i(2)})):
        make_optimizer(method, Space.box(-1, 1, dim=2), **opts)
    assert lap3.LaP3Config(cp=np.float32(0.5)).cp == pytest.approx(0.5)


@pytest.mark.parametrize("method,option", [("lap3", "normalize"), ("lap3", "persist"),
                                           ("lap3", "descend"), ("cmaes", "restarts"),
                                           ("cem", "fit_std"), ("mppi", "include_mean")])
@pytest.mark.parametrize("value", [1, 0, "yes", None])
def test_bool_options_refuse_non_bools(method, option, value):
    with pytest.raises(ValueError, match=f"{option}: expected True or False"):
        make_optimizer(method, Space.box(-1, 1, dim=2), **{option: value})
    make_optimizer(method, Space.box(-1, 1, dim=2), **{option: np.bool_(True)})


@pytest.mark.parametrize("flag", ["vectorized", "asynchronous", "progress"])
def test_minimize_flags_refuse_non_bools(flag):
    with pytest.raises(TypeError, match=f"{flag}: expected True or False"):
        lap3.minimize(sphere, (-1, 1), 5, method="random", dim=2, **{flag: 1})


def test_numeric_options_refuse_text():
    with pytest.raises(ValueError, match="cp: expected a number, got 'abc'"):
        make_optimizer("lap3", Space.box(-1, 1, dim=2), cp="abc")
    with pytest.raises(ValueError, match="n_init: expected an integer, got 5.0"):
        make_optimizer("lap3", Space.box(-1, 1, dim=2), n_init=5.0)
    with pytest.raises(ValueError, match="ucb: expected a string"):
        make_optimizer("lap3", Space.box(-1, 1, dim=2), ucb=None)
    with pytest.raises(ValueError, match="batch_size"):
        lap3.minimize(sphere, (-1, 1), 5, method="random", dim=2, batch_size=True)


def _scalar_fields(method: str):
    from lap3._checks import _field_kinds

    klass = make_optimizer(method, Space.box(-1, 1, dim=2)).Config
    defaults = {f.name: f.default for f in dataclasses.fields(klass)}
    return klass, [(name, kinds, defaults[name]) for name, kinds, _ in _field_kinds(klass)]


@pytest.mark.parametrize("method", METHODS)
def test_every_config_checks_its_scalar_fields(method):
    klass, fields = _scalar_fields(method)
    for name, kinds, default in fields:
        if "bool" in kinds:
            for bad in (1, "yes"):
                with pytest.raises(TypeError, match=name):
                    klass(**{name: bad})
        elif "float" in kinds:
            for bad in (float("nan"), float("inf"), "abc"):
                with pytest.raises((TypeError, ValueError), match=name):
                    klass(**{name: bad})
        elif "int" in kinds and isinstance(default, int):
            cfg = klass(**{name: np.int64(default)})
            assert type(getattr(cfg, name)) is int, name
