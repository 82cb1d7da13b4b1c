"""LaP3's final elitist phase (lap3.optimizers.polish)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

import lap3
from lap3.optimizers.lap3 import LaP3, LaP3Config
from lap3.optimizers.polish import BOX_STEP, PRIOR_STEP, polish_run, polish_share, polish_start, polish_step
from lap3.space import Space

from .conftest import assert_resumes_exactly


def sphere(X: np.ndarray) -> np.ndarray:
    return ((np.atleast_2d(X) - 0.3) ** 2).sum(axis=1)


def test_polish_starts_after_its_share_of_the_budget() -> None:
    assert polish_start(1000, 0.35) == 650
    assert polish_start(200, 0.1) == 180
    assert polish_start(None, 0.35) is None
    assert polish_start(1000, 0.0) is None


def test_step_is_the_best_live_runs_mean_std_else_a_share_of_the_box() -> None:
    box = Space.box(np.zeros(3), np.array([1.0, 2.0, 3.0]))
    def run(best: float, stds: list[float]) -> SimpleNamespace:
        return SimpleNamespace(best_value=best, cma=SimpleNamespace(es=SimpleNamespace(
            stds=np.array(stds))))

    runs = {0: run(2.0, [9.0, 9.0]), 1: run(1.0, [0.1, 0.3])}
    assert polish_step(box, SimpleNamespace(streams=runs)) == pytest.approx(0.2)
    assert polish_step(box, SimpleNamespace(streams={})) == pytest.approx(BOX_STEP * 2.0)
    assert polish_step(box, object()) == pytest.approx(BOX_STEP * 2.0)  # a sampler without runs
    free = Space.gaussian(np.zeros(2), sigma0=2.0)
    assert polish_step(free, object()) == pytest.approx(PRIOR_STEP * 2.0)


def test_the_last_share_is_an_elitist_cma_es_around_the_best_point() -> None:
    """Before 70 of 100 evaluations the tree proposes; from there one elitist pycma run whose
    first generation is N(best, step^2 I), and the tree is no longer rebuilt."""
    d = 10
    space = Space.box(np.zeros(d), np.ones(d))
    opt = LaP3(space, seed=1, config=LaP3Config(polish=0.3, budget_hint=100, n_init=20,
                                                polish_after="mark"))
    while opt.n_told < 70:
        X = opt.ask(5)
        opt.tell(X, sphere(X))
    assert opt._polish is None
    best, epoch = opt.best_x.copy(), opt._epoch
    step = polish_step(space, opt.sampler)
    X = opt.ask(10)
    run = opt._polish
    assert run is not None and run.es.opts["CMA_elitist"] is True
    assert run.es.popsize == 10  # pycma's 4 + 3 ln D
    Z = (X - best) / step
    assert abs(Z.mean()) < 0.35 and 0.7 < Z.std() < 1.3
    opt.tell(X, sphere(X))
    while opt.n_told < 100:
        X = opt.ask(5)
        opt.tell(X, sphere(X))
    assert opt._epoch == epoch
    assert run.es.countevals == 30  # every polish candidate reached the run
    assert opt.best_value <= sphere(best)[0]


def test_minimize_tells_lap3_its_budget_and_polish_runs() -> None:
    res = lap3.minimize(sphere, (np.zeros(4), np.ones(4)), 60, method="lap3", seed=0,
                        batch_size=5, polish=0.5, polish_after="mark")
    assert res.nfev == 60
    assert res.optimizer.config.budget_hint == 60
    run = res.optimizer._polish
    assert run is not None
    es = run.es  # the last 30 went to the run; pycma counts whole generations (8 at D=4)
    assert es.popsize == 8 and es.countevals == 24


def test_default_polishes_only_with_a_known_budget_and_presets_turn_it_off() -> None:
    """The default spends 65 % of a known budget on the polish run with the CMA-ES sampler only;
    ask/tell without a budget never polishes, nor do LaMCTS and the paper's and planning presets."""
    from lap3.optimizers.lamcts import LaMCTSConfig
    from lap3.optimizers.presets import lap3_options

    assert LaP3Config().polish is None and LaMCTSConfig().polish == 0.0
    assert LaP3Config().polish_after == "retired" and LaP3Config().boundary == "resample"
    assert polish_share(None, "cmaes") == 0.65 and polish_share(0.2, "cmaes") == 0.2
    for other in ("categorical", "turbo", "uniform"):
        assert polish_share(None, other) == 0.0 and polish_share(0.3, other) == 0.3
    assert LaP3(Space.box(np.zeros(3), np.ones(3)), config=LaP3Config(budget_hint=200))._polish_at == 70
    cat = LaP3Config(budget_hint=200, sampler="categorical", categories=3)
    assert LaP3(Space.gaussian(np.zeros(6)), config=cat)._polish_at is None
    opt = LaP3(Space.box(np.zeros(3), np.ones(3)), seed=0)
    while opt.n_told < 80:
        X = opt.ask(4)
        opt.tell(X, sphere(X))
    assert opt._polish is None
    for family in ("nav", "minigrid", "compiler", "molecules", "control"):
        for name in ("paper", "recommended"):
            assert lap3_options(name, family).get("polish") == 0.0, (name, family)
    assert lap3_options("paper", "synthetic")["polish"] == 0.0
    assert "polish" not in lap3_options("recommended", "synthetic")


def test_polish_resumes_exactly() -> None:
    space = Space.box(np.zeros(3), np.ones(3))
    assert_resumes_exactly("lap3", space, sphere, 30, q=3, polish=0.4, budget_hint=90, n_init=12,
                           polish_after="mark")


@pytest.mark.parametrize(("options", "match"), [({"polish": 1.0, "budget_hint": 10}, "polish"),
                                                ({"polish": -0.1, "budget_hint": 10}, "polish"),
                                                ({"budget_hint": 0}, "budget_hint")])
def test_bad_polish_options_are_named(options: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        LaP3Config(**options)


def _run_until(opt: LaP3, f: Any, n: int) -> int | None:
    """Ask/tell one at a time up to ``n`` evaluations; the evaluation at which polish began."""
    start = None
    while opt.n_told < n:
        X = opt.ask(1)
        if start is None and opt._polish is not None:
            start = opt.n_told
        opt.tell(X, f(X))
    return start


def test_after_retired_a_still_improving_first_run_is_never_polished() -> None:
    """On a sphere the first CMA-ES run improves to the end and never retires: with
    ``polish_after="retired"`` the whole budget goes to the search, whose values are those of
    a run with no polish at all (same seed); ``"mark"`` starts the polish run at the mark."""
    space = Space.box(np.zeros(6), np.ones(6))
    cfg = {"budget_hint": 300, "n_init": 20, "polish": 0.5}
    after = LaP3(space, seed=4, config=LaP3Config(polish_after="retired", **cfg))
    assert _run_until(after, sphere, 300) is None
    assert after.sampler.n_ended == 0
    plain = LaP3(space, seed=4, config=LaP3Config(**{**cfg, "polish": 0.0}))
    _run_until(plain, sphere, 300)
    assert np.array_equal(after.store.values, plain.store.values)
    mark = LaP3(space, seed=4, config=LaP3Config(polish_after="mark", **cfg))
    assert _run_until(mark, sphere, 300) == 150


def rastrigin(X: np.ndarray) -> np.ndarray:
    Z = 10.24 * np.atleast_2d(X) - 5.12 + 1.3
    return 10 * Z.shape[1] + (Z**2 - 10 * np.cos(2 * np.pi * Z)).sum(axis=1)


def test_after_retired_the_polish_starts_at_the_mark_once_a_run_has_retired() -> None:
    """Runs that stall for ``stall`` candidates retire; with one retired before the mark, the
    polish run starts at the mark exactly, as with ``"mark"``, and the two searches agree
    up to it."""
    space = Space.box(np.zeros(4), np.ones(4))
    cfg = {"budget_hint": 1200, "n_init": 20, "polish": 0.5, "stall": 30}
    after = LaP3(space, seed=2, config=LaP3Config(polish_after="retired", **cfg))
    mark = LaP3(space, seed=2, config=LaP3Config(polish_after="mark", **cfg))
    assert _run_until(after, rastrigin, 1200) == 600 == _run_until(mark, rastrigin, 1200)
    assert after.sampler.n_ended >= 1 and after.sampler.n_retired >= 1
    assert np.array_equal(after.store.values, mark.store.values)


def test_after_retired_the_polish_waits_for_the_first_run_to_end() -> None:
    """With no run ended at the mark, the polish run starts right after the first one has."""
    space = Space.box(np.zeros(4), np.ones(4))
    opt = LaP3(space, seed=0, config=LaP3Config(budget_hint=400, n_init=20, polish=0.9,
                                                polish_after="retired", stall=60))
    ended_at = None
    while opt.n_told < 400:
        X = opt.ask(1)
        if opt._polish is not None:
            break
        opt.tell(X, rastrigin(X))
        if ended_at is None and opt.sampler.n_ended:
            ended_at = opt.n_told
    assert opt._polish is not None and ended_at is not None
    assert opt.n_told == max(ended_at, 40)


def test_polish_after_resumes_exactly() -> None:
    space = Space.box(np.zeros(3), np.ones(3))
    assert_resumes_exactly("lap3", space, rastrigin, 60, q=3, polish=0.5, budget_hint=180,
                           n_init=12, stall=20, polish_after="retired")


def test_bad_polish_after_is_named() -> None:
    with pytest.raises(ValueError, match="polish_after"):
        LaP3Config(polish_after="later")


def test_a_mark_at_zero_waits_for_a_told_sample() -> None:
    """With a share so large that the mark is the first evaluation, the polish run has no best
    sample to start from until one is told: the first ask is the initial design."""
    space = Space.box(np.zeros(3), np.ones(3))
    opt = LaP3(space, seed=0, config=LaP3Config(polish=0.99, budget_hint=10, n_init=4,
                                                polish_after="mark"))
    X = opt.ask(2)
    assert opt._polish is None
    opt.tell(X, sphere(X))
    opt.ask(2)
    assert opt._polish is not None


def test_after_retired_sees_the_runs_inside_a_flow_latent() -> None:
    """With ``sampling_latent="realnvp"`` the CMA-ES runs live inside the flow sampler; a run
    retired there starts the polish run as it would without the flow."""
    space = Space.box(np.zeros(4), np.ones(4))
    opt = LaP3(space, seed=1, config=LaP3Config(sampling_latent="realnvp", budget_hint=160,
                                                n_init=20, polish=0.5, stall=4, flow_steps=5))
    start = _run_until(opt, rastrigin, 160)
    assert opt.flow_sampler is not None and opt.flow_sampler.inner.n_ended >= 1
    assert start is not None and start >= 80


def _polished(covariance: str | None) -> Any:
    """pycma's state at the end of a polish run on a rotated ellipsoid in 4-D (400 evaluations,
    the last 200 polishing), with ``polish_covariance`` as given (None: the default)."""
    d = 4
    R = np.linalg.qr(np.random.default_rng(0).normal(size=(d, d)))[0]

    def ellipsoid(X: np.ndarray) -> np.ndarray:
        Z = (np.atleast_2d(X) - 0.5) @ R.T
        return (Z ** 2 * np.logspace(0, 4, d)).sum(axis=1)

    extra = {} if covariance is None else {"polish_covariance": covariance}
    opt = LaP3(Space.box(np.zeros(d), np.ones(d)), seed=0, config=LaP3Config(
        polish=0.5, budget_hint=400, n_init=20, polish_after="mark", **extra))
    while opt.n_told < 400:
        X = opt.ask(4)
        opt.tell(X, ellipsoid(X))
    assert opt._polish is not None
    return opt._polish.es


def test_the_polish_run_is_diagonal_by_default_and_full_on_request() -> None:
    """The default polish run adapts one scale per coordinate and no correlations (pycma's
    ``CMA_diagonal``); with ``"full"`` it learns the ellipsoid's rotation (docs/algorithm.md §6)."""
    assert LaP3Config().polish_covariance == "diagonal"
    diag = _polished(None)
    assert diag.sm.covariance_matrix is None  # no full matrix kept
    scales = np.asarray(diag.sigma_vec.scaling)
    assert scales.shape == (4,) and scales.max() / scales.min() > 1.5  # adapted per coordinate
    full = _polished("full")
    C = np.asarray(full.sm.covariance_matrix)
    corr = C / np.sqrt(np.outer(np.diag(C), np.diag(C)))
    assert np.abs(corr[np.triu_indices(4, 1)]).max() > 0.5  # correlations learnt
    assert np.all(np.asarray(full.sigma_vec.scaling) == 1.0)


def test_polish_covariance_resumes_exactly_and_bad_values_are_named() -> None:
    space = Space.box(np.zeros(3), np.ones(3))
    for covariance in ("diagonal", "full"):
        assert_resumes_exactly("lap3", space, sphere, 30, q=3, polish=0.4, budget_hint=90,
                               n_init=12, polish_after="mark", polish_covariance=covariance)
    with pytest.raises(ValueError, match="polish_covariance"):
        LaP3Config(polish_covariance="sep")
    with pytest.raises(ValueError, match="polish covariance"):
        polish_run(space, np.random.default_rng(0), np.zeros(3), 0.1, covariance="sep")
