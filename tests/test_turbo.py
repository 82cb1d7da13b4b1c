"""TuRBO inner solver (lap3.samplers.turbo): contract, reproducibility, trust-region schedule, region
restriction, unbounded spaces."""

import numpy as np
import pytest

import lap3
from lap3 import Space
from lap3.registry import make_optimizer
from lap3.samplers import LeafContext
from lap3.samplers.turbo import TuRBOSampler

from .conftest import ackley, assert_resumes_exactly, sphere
from .paired import assert_beats, best_values, random_search_2x

SMALL = {"n_init": 10, "repartition_every": 10, "leaf_size": 8, "sampler": "turbo"}


def test_turbo_stays_in_box_and_beats_random_search_with_twice_the_budget():
    wins = 0
    for seed in range(4):
        res = lap3.minimize(sphere, (-5, 5), 60, method="lap3", dim=4, seed=seed,
                            vectorized=True, **SMALL)
        assert res.nfev == 60
        assert np.all(np.abs(res.history.X) <= 5)
        rs = lap3.minimize(sphere, (-5, 5), 120, method="random", dim=4, seed=seed,
                           vectorized=True)
        wins += res.fun < rs.fun
    assert wins >= 3


def test_turbo_reproducible_and_resumes_exactly():
    assert_resumes_exactly("lap3", Space.box(-5, 10, dim=3), ackley, steps=16, seed=5, **SMALL)


def _ctx(X, values):
    return LeafContext(key=(0,), epoch=1, indices=np.arange(len(X)), X=X, utility=-values,
                       region=None, holds_best=True)


def test_trust_region_halves_after_failures_and_restarts():
    sp = Space.box(0, 1, dim=2)
    s = TuRBOSampler(sp, np.random.default_rng(0), batch=2, fail_tol=2, succ_tol=2,
                     length_min=0.1)
    X0 = np.random.default_rng(1).random((8, 2))
    ctx = _ctx(X0, np.arange(8.0))  # best value 0 at row 0
    row = 100
    lengths = []
    for _ in range(8):
        X, toks = s.propose(ctx, 2)
        s.observe(toks, np.array([5.0, 5.0]), np.array([row, row + 1]))  # never better
        row += 2
        lengths.append(s.regions[toks[0][0]].length if toks[0][0] in s.regions else None)
    assert lengths == [0.8, 0.4, 0.4, 0.2, 0.2, 0.1, 0.1, None]  # halved per 2 failures, dropped
    X, toks = s.propose(ctx, 1)  # a new region starts at the leaf's best
    assert s.regions[toks[0][0]].length == 0.8


def test_trust_region_doubles_after_successes():
    sp = Space.box(0, 1, dim=2)
    s = TuRBOSampler(sp, np.random.default_rng(0), batch=1, succ_tol=2)
    ctx = _ctx(np.random.default_rng(1).random((6, 2)), np.arange(6.0) + 10)
    for i, v in enumerate([9.0, 8.0]):
        _, toks = s.propose(ctx, 1)
        s.observe(toks, np.array([v]), np.array([50 + i]))
    assert s.regions[toks[0][0]].length == pytest.approx(1.6)
    assert s.regions[toks[0][0]].best_value == 8.0


def test_lamcts_turbo_keeps_candidates_in_region_and_unbounded_space_works():
    opt = make_optimizer("lamcts", Space.box(-5, 5, dim=3), seed=0, sampler="turbo", n_init=10,
                         leaf_size=8, repartition_every=10)
    inside = []
    for _ in range(30):
        X = opt.ask(2)
        if opt.tree is not None and opt.last_path:
            Z = opt.latent_map.transform(X, None)
            inside.append(bool(opt.tree.contains(opt.last_path[-1], Z).all()))
        opt.tell(X, sphere(X))
    assert len(inside) > 20 and np.mean(inside) >= 0.9
    # Unbounded (prior N(2, 1) per coordinate, optimum 3.5 sigma away): beats random search,
    # which samples the prior, given twice the budget, on 20 paired seeds.
    space = dict(bounds=None, dim=None, x0=np.full(3, 2.0), sigma0=1.0)
    best = best_values("lap3", 40, fun=sphere, batch_size=5, **space, **SMALL)
    assert_beats(best, random_search_2x(40, fun=sphere, **space), max_median_ratio=0.2)


def test_bad_turbo_options_are_named():
    with pytest.raises(ValueError, match="turbo_batch"):
        make_optimizer("lap3", Space.box(-1, 1, dim=2), sampler="turbo", turbo_batch=0)
    with pytest.raises(ValueError, match="sampler"):
        make_optimizer("lap3", Space.box(-1, 1, dim=2), sampler="bo")
