"""TuRBO inner solver (lap3.samplers.turbo): contract, reproducibility, trust-region schedule, region
restriction, unbounded spaces."""

import numpy as np
import pytest

import lap3
from lap3 import Space
from lap3.registry import make_optimizer
from lap3.samplers import LeafContext
from lap3.samplers.turbo import TuRBOSampler, _Region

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
                     length_min=0.1, restart_design=0)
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


def _collapse(s, ctx, row=100):
    """Tell the sampler's region failures until it is dropped; returns the next free row."""
    for _ in range(50):
        X, toks = s.propose(ctx, 2)
        s.observe(toks, np.array([5.0, 5.0]), np.array([row, row + 1]))
        row += 2
        if not s.regions:
            return row
    raise AssertionError("the region never collapsed")


def test_a_collapsed_region_restarts_from_its_own_design():
    sp = Space.box(0, 1, dim=2)
    s = TuRBOSampler(sp, np.random.default_rng(0), batch=2, fail_tol=1, length_min=0.1,
                     restart_design=6)
    X0 = 0.4 + 0.1 * np.random.default_rng(1).random((8, 2))  # the leaf: [0.4, 0.5]^2
    ctx = _ctx(X0, np.arange(8.0))  # best value 0 at row 0
    row = _collapse(s, ctx)
    assert s._spent == {0}  # the dropped region's best point is spent
    X, toks = s.propose(ctx, 3)  # the leaf's best is spent: TuRBO-1's restart
    rid = toks[0][0]
    region = s.regions[rid]
    assert region.own_only and region.origin == 0 and region.best_idx == -1
    assert {t[1] for t in toks} == {region.design_bid}
    s.on_rebuild()  # the design is not drawn for a leaf: it survives a rebuild, and the
    X2, toks2 = s.propose(ctx, 3)  # spent leaf goes on with its restart
    assert {t[0] for t in toks2} == {rid} and {t[1] for t in toks2} == {region.design_bid}
    D = np.vstack([X, X2])
    assert np.all((D >= 0) & (D <= 1))
    # a Sobol design over the whole box, not points around the spent centre or in the leaf
    assert np.ptp(D, axis=0).min() > 0.5 and np.median(np.abs(D - X0[0]).max(axis=1)) > 0.2
    values = np.array([7.0, 3.0, 9.0, 6.0, 8.0, 4.0])
    s.observe(toks + toks2, values, np.arange(row, row + 6))
    assert (region.best_value, region.best_idx) == (3.0, row + 1)
    assert region.length == 0.8 and region.fail == 0  # the design is no failed batch
    U, y = s._training_data(region, ctx)  # the GP sees the region's own points only
    assert sorted(y) == sorted(values)
    s.on_rebuild()
    _, toks3 = s.propose(ctx, 1)  # its best lies outside the leaf: still found by its origin
    assert toks3[0][0] == rid and toks3[0][1] > region.design_bid
    # restart_design=0: the new region starts at the leaf's best with the leaf's samples
    s0 = TuRBOSampler(sp, np.random.default_rng(0), batch=2, fail_tol=1, length_min=0.1,
                      restart_design=0)
    _collapse(s0, ctx)
    _, toks = s0.propose(ctx, 1)
    assert s0.regions[toks[0][0]].best_idx == 0 and not s0.regions[toks[0][0]].own_only


def test_fresh_fit_starts_from_the_reference_values_whatever_came_before():
    """fit="fresh": the hyperparameters depend on the data only (as TuRBO-1 refits from its
    initial values each batch), with the reference's noise floor; fit="warm" reuses a fit."""
    rng = np.random.default_rng(3)
    U = rng.random((30, 3))
    y = np.sin(6 * U[:, 0]) + U[:, 1] ** 2
    sp = Space.box(0, 1, dim=3)
    fits = {}
    for mode in ("fresh", "warm"):
        s = TuRBOSampler(sp, np.random.default_rng(0), fit=mode)
        a = s._fit(s.regions.setdefault(0, _Region(0.8, 0.0, 0)), U[:20], y[:20])
        region = s.regions[0]
        region.since_fit = 0
        b = s._fit(region, U, y)  # warm: reuses the kernel fitted on the first 20 points
        c = TuRBOSampler(sp, np.random.default_rng(0), fit=mode)._fit(_Region(0.8, 0.0, 0), U, y)
        fits[mode] = (a, b, c)
    a, b, c = fits["fresh"]
    assert np.allclose(b.theta, c.theta)
    assert np.exp(b.theta[-1]) >= 5e-4 - 1e-12  # the reference's noise floor
    a, b, c = fits["warm"]
    assert np.allclose(b.theta, a.theta)  # no refit within refit_every
    assert not np.allclose(b.theta, c.theta)


def test_turbo_restarts_resume_exactly():
    opts = {**SMALL, "n_init": 10, "turbo_batch": 3}
    opt = make_optimizer("lap3", Space.box(-5, 10, dim=2), seed=0, **opts)
    for _ in range(60):
        X = opt.ask(3)
        opt.tell(X, ackley(X))
    restarts = [r for r in opt.sampler.regions.values() if r.origin >= 0]
    assert opt.sampler._spent and restarts and len(restarts[0].own) > 6  # a design, then on
    assert_resumes_exactly("lap3", Space.box(-5, 10, dim=2), ackley, steps=60, seed=0, **opts)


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
    with pytest.raises(ValueError, match="turbo_fit"):
        make_optimizer("lap3", Space.box(-1, 1, dim=2), sampler="turbo", turbo_fit="cold")
    with pytest.raises(ValueError, match="turbo_restart_design"):
        make_optimizer("lap3", Space.box(-1, 1, dim=2), sampler="turbo",
                       turbo_restart_design=-1)
