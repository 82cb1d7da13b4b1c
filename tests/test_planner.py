"""The planner on analytic dynamics (a 2-D point mass), no simulator or gym needed."""

from __future__ import annotations

import numpy as np
import pytest

from lap3 import ObjectiveError, available_methods
from lap3.planning.planner import Planner

TARGET = np.array([0.8, -0.5])
H, A = 12, 2
STEP = 0.1


def model(state: np.ndarray, actions: np.ndarray, drift: float = 0.0
          ) -> tuple[np.ndarray, np.ndarray]:
    """Point mass: x_{t+1} = x_t + STEP tanh(a_t) (+ drift along x); cost = distance to TARGET
    summed over the steps. Returns (returns (B,), final positions (B, 2) as features)."""
    steps = STEP * np.tanh(actions) + np.array([drift, 0.0])
    pos = np.asarray(state, dtype=float)[None, None, :] + np.cumsum(steps, axis=1)
    returns = -np.linalg.norm(pos - TARGET, axis=2).sum(axis=1)
    return returns, pos[:, -1]


def returns_only(state: np.ndarray, actions: np.ndarray) -> np.ndarray:
    return model(state, actions)[0]


def make(method: str = "lap3", seed: int = 0, **kw: object) -> Planner:
    opts: dict[str, object] = {"budget": 200, "sigma0": 1.0, "seed": seed}
    if method == "lap3":
        opts.update(n_init=20, leaf_size=10, repartition_every=20)
    opts.update(kw)
    return Planner(method, horizon=H, action_dim=A, evaluate=model, **opts)  # type: ignore[arg-type]


START = np.zeros(2)


@pytest.mark.parametrize("method", ["lap3", "cem", "cmaes"])
def test_plan_beats_random_actions(method: str) -> None:
    planner = make(method, popsize=20) if method == "cem" else make(method)
    plan = planner.plan(START)
    assert plan.shape == (H, A)
    best = float(model(START, plan[None])[0][0])
    res = planner.last_result
    assert res is not None and res.nfev == 200 and np.isclose(res.fun, best)
    assert np.all(np.diff(res.history.best_so_far) >= 0)  # rewards: best-so-far rises
    rand = returns_only(START, np.random.default_rng(1).standard_normal((2000, H, A)))
    assert best > np.quantile(rand, 0.99)


@pytest.mark.parametrize("method", available_methods())
def test_every_registered_method_plans(method: str) -> None:
    planner = Planner(method, horizon=4, action_dim=A, evaluate=returns_only, budget=30,
                      sigma0=1.0, seed=0)
    plan = planner.plan(START)
    assert plan.shape == (4, A) and np.all(np.isfinite(plan))
    assert planner.last_result is not None and planner.last_result.nfev == 30


def test_determinism_per_seed() -> None:
    a, b, c = make(seed=3).plan(START), make(seed=3).plan(START), make(seed=4).plan(START)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    p = make(seed=3)
    p.plan(START)
    second = p.plan(START)  # plan number 1 uses another child seed
    assert not np.array_equal(second, a)
    p.reset(3)
    assert np.array_equal(p.plan(START), a)


def test_open_loop_act_follows_the_plan() -> None:
    p = make("cem", popsize=20, budget=60)
    state = START.copy()
    acts = []
    for _ in range(H):
        acts.append(p.act(state))
        state = state + STEP * np.tanh(acts[-1])
    assert p.n_plans == 1 and p.t == H
    assert np.array_equal(np.array(acts), p.current_plan)
    p.act(state)  # the plan is used up: plan again
    assert p.n_plans == 2


def run_episode(p: Planner, steps: int, drift: float) -> float:
    state = START.copy()
    cost = 0.0
    for _ in range(steps):
        a = p.act(state)
        state = state + STEP * np.tanh(a) + np.array([drift, 0.0])
        cost += float(np.linalg.norm(state - TARGET))
    return cost


def test_replanning_warm_start_and_feedback() -> None:
    k = 3
    p = make("cem", popsize=20, budget=100, replan_every=k)
    state = START.copy()
    p.act(state)
    first = p.current_plan
    assert first is not None
    for _ in range(k - 1):
        p.act(state)
    p.act(state)  # replans from the (unchanged) state, warm-started from the shifted plan
    assert p.n_plans == 2
    res = p.last_result
    assert res is not None and res.nfev == 100
    warm = np.zeros_like(first)
    warm[: H - k] = first[k:]
    assert np.array_equal(res.history.X[0], warm.ravel())  # the warm start, evaluated first
    assert np.isclose(res.history.values[0], model(state, warm[None])[0][0])
    assert res.fun >= res.history.values[0]

    # The true system drifts; the model does not know it. Replanning corrects, open loop not.
    drift = 0.03
    closed = run_episode(make("cem", popsize=20, budget=100, replan_every=2), 2 * H, drift)
    opened = run_episode(make("cem", popsize=20, budget=100), 2 * H, drift)
    assert closed < 0.8 * opened


def test_features_feed_the_latent() -> None:
    p = make("lap3", latent="features")
    p.plan(START)
    res = p.last_result
    assert res is not None
    assert res.optimizer.store.features.shape == (200, 2)


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="horizon"):
        Planner("cem", horizon=0, action_dim=2, evaluate=model)
    with pytest.raises(ValueError, match="replan_every"):
        Planner("cem", horizon=3, action_dim=2, evaluate=model, replan_every=4)
    with pytest.raises(ValueError, match="unknown option"):
        Planner("cem", horizon=3, action_dim=2, evaluate=model, cp=1.0)
    with pytest.raises(ValueError, match="unknown optimiser"):
        Planner("nope", horizon=3, action_dim=2, evaluate=model)
    with pytest.raises(ValueError, match="sigma0"):
        Planner("cem", horizon=3, action_dim=2, evaluate=model, sigma0=0.0)
    with pytest.raises(TypeError, match="evaluate"):
        Planner("cem", horizon=3, action_dim=2, evaluate=None)  # type: ignore[arg-type]
    p = Planner("random", horizon=3, action_dim=2, evaluate=model, budget=5)
    with pytest.raises(ValueError, match="warm_start"):
        p.plan(START, warm_start=np.zeros(5))
    bad = Planner("random", horizon=3, action_dim=2, budget=5,
                  evaluate=lambda s, X: np.zeros(X.shape[0] + 1))
    with pytest.raises(ObjectiveError, match="expected 1 values"):
        bad.plan(START)


def test_executor_plans_equal_sequential_plans() -> None:
    from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

    ref = make(batch_size=10, latent="features")
    want = ref.plan(START)
    feats = ref.last_result.optimizer.store.features
    with ThreadPoolExecutor(2) as threads, ProcessPoolExecutor(2) as procs:
        for ex, chunk in ((threads, None), (threads, 4), (procs, 5)):
            p = make(batch_size=10, latent="features", executor=ex, chunk_size=chunk)
            assert np.array_equal(p.plan(START), want)
            assert np.array_equal(p.last_result.optimizer.store.features, feats)
        a = make(batch_size=4, executor=threads, asynchronous=True).plan(START)
        b = make(batch_size=4, executor=threads, asynchronous=True).plan(START)
        assert np.array_equal(a, b)
    with pytest.raises(ValueError, match="asynchronous"):
        make(asynchronous=True)
    with pytest.raises(ValueError, match="chunk_size"):
        make(chunk_size=0)
