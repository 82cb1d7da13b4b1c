"""How persistent CMA-ES runs keep to a box (lap3.samplers.cmaes.CMAStream's ``boundary``)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from lap3.optimizers.lap3 import LaP3, LaP3Config
from lap3.optimizers.polish import polish_run
from lap3.samplers.cma_stream import RESAMPLE_TRIES, CMAStream
from lap3.space import Space


def _draws(boundary: str, lo: float, hi: float, sigma: float, n_gen: int = 200) -> np.ndarray:
    """First coordinates of ``n_gen`` generations of a 1-D run that is never told anything
    but the same value (so its mean and step stay where they started)."""
    space = Space.box(np.array([lo]), np.array([hi]))
    run = CMAStream(np.array([0.5]), sigma, np.random.default_rng(3), space, popsize=10,
                    boundary=boundary, options={"CMA_on": 0, "AdaptSigma": False})
    out = []
    for _ in range(n_gen):
        X, ids = run.ask(10)
        out.append(X[:, 0])
        run.tell(ids, np.zeros(10))
    return np.concatenate(out)


def test_resampled_draws_are_the_gaussian_truncated_to_the_box() -> None:
    """Oracle: scipy's truncated normal N(0.5, 0.4^2) on [0, 1]. pycma's BoundTransform gives
    another law (it folds the tails back into the box), which the same test rejects."""
    lo, hi, mu, sd = 0.0, 1.0, 0.5, 0.4
    law = stats.truncnorm((lo - mu) / sd, (hi - mu) / sd, loc=mu, scale=sd)
    x = _draws("resample", lo, hi, sd)
    assert x.min() >= lo and x.max() <= hi
    assert stats.kstest(x, law.cdf).pvalue > 0.01
    folded = _draws("transform", lo, hi, sd)
    assert folded.min() >= lo and folded.max() <= hi
    assert stats.kstest(folded, law.cdf).pvalue < 1e-6


def test_pycma_runs_unbounded_and_is_told_its_own_draws() -> None:
    space = Space.box(np.zeros(4), np.ones(4))
    run = CMAStream(np.full(4, 0.5), 0.6, np.random.default_rng(0), space, boundary="resample")
    assert run.es.boundary_handler is None or not run.es.boundary_handler.has_bounds()
    X, ids = run.ask(run.popsize)
    raw = np.array(run._gens[0]["raw"])
    assert np.array_equal(X, raw)  # every one was drawn inside: nothing clipped
    assert np.all((X >= 0) & (X <= 1))
    run.tell(ids, ((X - 0.2) ** 2).sum(axis=1))
    assert run.n_generations == 1


def test_after_the_tries_a_candidate_is_clipped_into_the_box() -> None:
    """A step 1e4 times the box's width: a draw lands inside with probability ~4e-5, so
    after :data:`RESAMPLE_TRIES` draws nearly every candidate is clipped onto a face."""
    space = Space.box(np.zeros(2), np.ones(2))
    run = CMAStream(np.full(2, 0.5), 1e4, np.random.default_rng(1), space, boundary="resample")
    X, _ = run.ask(run.popsize)
    assert np.all((X >= 0) & (X <= 1))
    on_face = np.isin(X, [0.0, 1.0]).all(axis=1)
    assert on_face.mean() > 0.5
    assert RESAMPLE_TRIES == 100


def test_an_unbounded_space_ignores_the_boundary() -> None:
    space = Space.gaussian(np.zeros(3), sigma0=1.0)
    a = CMAStream(np.zeros(3), 1.0, np.random.default_rng(5), space, boundary="resample")
    b = CMAStream(np.zeros(3), 1.0, np.random.default_rng(5), space, boundary="transform")
    assert np.array_equal(a.ask(7)[0], b.ask(7)[0])


def test_lap3_and_its_polish_run_pass_the_boundary_on() -> None:
    space = Space.box(np.zeros(5), np.ones(5))
    opt = LaP3(space, seed=0, config=LaP3Config(boundary="resample", polish=0.5,
                                                budget_hint=80, n_init=10))
    while opt.n_told < 80:
        X = opt.ask(5)
        assert np.all((X >= 0) & (X <= 1))
        opt.tell(X, ((X - 0.9) ** 2).sum(axis=1))
    assert opt._polish is not None and opt._polish._resample
    assert all(s.cma._resample for s in opt.sampler.streams.values())
    assert opt.sampler.boundary == "resample"
    run = polish_run(space, np.random.default_rng(0), np.full(5, 0.5), 0.1)
    assert not run._resample  # the function's own default: pycma's transform


def test_bad_boundary_is_named() -> None:
    with pytest.raises(ValueError, match="boundary"):
        LaP3Config(boundary="reflect")
    with pytest.raises(ValueError, match="boundary"):
        CMAStream(np.zeros(2), 1.0, np.random.default_rng(0), Space.box(np.zeros(2), np.ones(2)),
                  boundary="clip")


@pytest.mark.parametrize("seed", [0, 1])
def test_resampling_lets_the_step_shrink_on_weierstrass(seed: int) -> None:
    """BBOB f16 instance 6 at D = 40, one run from the centre with a sixth of the box as its
    step and 4000 evaluations: under pycma's transform the step stays near 1.6 (regret 39.4
    and 36.8 with these seeds); with resampling it shrinks (2.65 and 3.33)."""
    ioh = pytest.importorskip("ioh")
    d = 40
    prob = ioh.get_problem(16, instance=6, dimension=d, problem_class=ioh.ProblemClass.BBOB)
    space = Space.box(np.full(d, -5.0), np.full(d, 5.0))
    regret = {}
    for boundary in ("transform", "resample"):
        run = CMAStream(np.zeros(d), 10 / 6, np.random.default_rng(seed), space,
                        boundary=boundary)
        best = np.inf
        while run.es.countevals < 100 * d:
            X, ids = run.ask(run.popsize)
            v = np.array([prob(x) for x in X])
            run.tell(ids, v)
            best = min(best, float(v.min()))
        regret[boundary] = best - prob.optimum.y
        assert np.all(np.abs(X) <= 5)
    assert regret["resample"] < 8 < 20 < regret["transform"], regret


def _one_at_a_time(run: CMAStream) -> list[np.ndarray]:
    """The oracle: pycma's generation, then for each candidate outside the box (in order) one
    ``ask(1)`` after another until one lands inside, at most RESAMPLE_TRIES (unclipped)."""
    lo, hi = run.space.lower, run.space.upper
    sols = run.es.ask()
    for j, x in enumerate(sols):
        tries = 0
        while tries < RESAMPLE_TRIES and not np.all((x >= lo) & (x <= hi)):
            x = run.es.ask(1)[0]
            tries += 1
        sols[j] = x
    return sols


@pytest.mark.parametrize(("x0", "sigma"), [(0.9, 0.3), (0.99, 0.5), (0.5, 50.0)])
def test_block_draws_give_the_one_at_a_time_candidates_and_stream(x0: float, sigma: float) -> None:
    """Near a corner most draws fall outside (and with step 50 nearly all, so candidates run
    out of tries): the block-wise redraws give the same candidates as drawing one at a time,
    and leave the random stream where the one-at-a-time draws do."""
    space = Space.box(np.zeros(4), np.ones(4))
    a = CMAStream(np.full(4, x0), sigma, np.random.default_rng(9), space, boundary="resample")
    b = CMAStream(np.full(4, x0), sigma, np.random.default_rng(9), space, boundary="resample")
    for _ in range(3):
        X, ids = a.ask(a.popsize)
        raw = _one_at_a_time(b)
        np.testing.assert_allclose(X, np.clip(raw, 0, 1), rtol=0, atol=1e-12)
        assert a._rng.standard_normal() == b._rng.standard_normal()
        values = ((X - 0.8) ** 2).sum(axis=1)
        a.tell(ids, values)
        b.es.tell(raw, values.tolist())  # pycma is told its own draws, clipped or not


def test_redraws_take_a_few_pycma_calls_not_one_per_draw() -> None:
    """At a corner of a 20-D box almost no draw lands inside, so each of the generation's
    candidates uses all RESAMPLE_TRIES draws (1200 in all); pycma is asked in doubling blocks."""
    d = 20
    space = Space.box(np.zeros(d), np.ones(d))
    run = CMAStream(np.full(d, 1.0), 0.5, np.random.default_rng(0), space, boundary="resample")
    calls = []
    ask = run.es.ask
    run.es.ask = lambda *a, **k: calls.append(a) or ask(*a, **k)  # type: ignore[method-assign]
    X, _ = run.ask(run.popsize)
    assert len(calls) <= 10, len(calls)
    assert np.all((X >= 0) & (X <= 1)) and np.isin(X, [0.0, 1.0]).any(axis=1).all()
