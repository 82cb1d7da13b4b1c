"""RealNVP sampling latent (appendix F.7, table 19 "LaP3 -latent Phi_h"): the flow itself
(invertibility, analytic gradients, likelihood, persistence, determinism, bad input) and LaP3
with ``sampling_latent="realnvp"`` (runs, reproducible, exact resume, refit cost at D=720)."""

import json
import time

import numpy as np
import pytest

import lap3
from lap3 import Optimizer, Space
from lap3.latents.realnvp import RealNVP
from lap3.registry import make_optimizer
from lap3.samplers import FlowSampler

from .conftest import ackley, sphere
from .paired import ACTIVE, BUDGET, PAIRED, assert_beats, best_values, random_search_2x
from .test_contract import run

FLOW = {"n_init": 10, "repartition_every": 10, "leaf_size": 8, "sampling_latent": "realnvp",
        "flow_steps": 20, "flow_hidden": 16}


def banana(n: int, dim: int, seed: int = 0) -> np.ndarray:
    """Correlated, non-Gaussian data: each coordinate bends on the square of the previous."""
    u = np.random.default_rng(seed).standard_normal((n, dim))
    x = u.copy()
    x[:, 1:] += 0.9 * u[:, :-1] ** 2
    return 3.0 * x + 1.0


def perturbed(dim: int, n_layers: int = 4, hidden: int = 8, seed: int = 0) -> RealNVP:
    """A flow whose output layers are not zero (so every gradient is non-trivial)."""
    f = RealNVP(dim, n_layers=n_layers, hidden=hidden, rng=np.random.default_rng(seed))
    f.fit(banana(100, dim), 0)
    rng = np.random.default_rng(seed + 1)
    for p in f.params:
        for k in p:
            p[k] = p[k] + 0.3 * rng.standard_normal(p[k].shape)
    return f


@pytest.mark.parametrize("dim, n_layers", [(2, 4), (5, 3), (8, 4)])
def test_inverse_is_exact_for_trained_flows(dim, n_layers):
    X = banana(300, dim)
    f = RealNVP(dim, n_layers=n_layers, hidden=16, rng=np.random.default_rng(0))
    f.fit(X, 200, lr=3e-3)
    Z = f.forward(X)
    assert np.abs(f.inverse(Z) - X).max() < 1e-10
    Zr = 2.0 * np.random.default_rng(1).standard_normal((50, dim))  # away from the data too
    assert np.abs(f.forward(f.inverse(Zr)) - Zr).max() < 1e-10
    assert f.inverse(Zr).dtype == np.float64


def test_untrained_flow_is_the_standardisation():
    X = banana(200, 4)
    f = RealNVP(4, rng=np.random.default_rng(0))
    f.fit(X, 0)
    np.testing.assert_allclose(f.forward(X), (X - X.mean(0)) / X.std(0), atol=1e-12)


@pytest.mark.parametrize("dim, n_layers", [(2, 4), (5, 3)])
def test_gradient_matches_finite_differences(dim, n_layers):
    f = perturbed(dim, n_layers)
    X = banana(40, dim, seed=3)
    _, grads = f.nll_and_grad(X)
    rng = np.random.default_rng(2)
    h = 1e-6
    for k in range(n_layers):
        for key in ("W1", "b1", "W2", "b2"):
            P = f.params[k][key]
            for _ in range(4):
                idx = tuple(int(rng.integers(0, s)) for s in P.shape)
                old = P[idx]
                P[idx] = old + h
                lp, _ = f.nll_and_grad(X)
                P[idx] = old - h
                lm, _ = f.nll_and_grad(X)
                P[idx] = old
                fd = (lp - lm) / (2 * h)
                assert grads[k][key][idx] == pytest.approx(fd, rel=1e-5, abs=1e-7), (k, key, idx)


def test_loss_is_the_negative_mean_log_prob():
    f = perturbed(3)
    X = banana(30, 3, seed=4)
    loss, _ = f.nll_and_grad(X)
    assert loss == pytest.approx(-f.log_prob(X).mean(), rel=1e-12)
    loss32, g32 = f.nll_and_grad(X, dtype=np.float32)
    assert loss32 == pytest.approx(loss, rel=1e-4) and g32[0]["W1"].dtype == np.float32


@pytest.mark.parametrize("dim", [2, 8])
def test_fit_increases_log_likelihood(dim):
    X = banana(500, dim)
    Xtest = banana(500, dim, seed=9)
    f = RealNVP(dim, hidden=16, rng=np.random.default_rng(0))
    f.fit(X, 0)
    before, before_test = f.log_prob(X).mean(), np.median(f.log_prob(Xtest))
    losses = f.fit(X, 200, lr=3e-3, rng=np.random.default_rng(1))
    assert losses.shape == (200,) and np.isfinite(losses).all()
    assert losses[-20:].mean() < losses[:20].mean()
    after = f.log_prob(X).mean()
    assert after > before + 0.1 * dim  # nats per dimension over the standardisation
    # held-out data (median: the banana's tails make the held-out mean noisy)
    assert np.median(f.log_prob(Xtest)) > before_test + 0.05 * dim
    # warm start: a second call continues from the trained weights
    f.fit(X, 100, lr=3e-3, rng=np.random.default_rng(2))
    assert f.log_prob(X).mean() > after


def test_state_dict_round_trip_gives_identical_outputs():
    X = banana(300, 6)
    f = RealNVP(6, hidden=16, rng=np.random.default_rng(0))
    f.fit(X, 50, rng=np.random.default_rng(1))
    state = f.state_dict()
    blob = json.loads(json.dumps({k: (v.tolist() if isinstance(v, np.ndarray) else v)
                                  for k, v in state.items()}))  # plain arrays and numbers
    g = RealNVP(6, hidden=16, rng=np.random.default_rng(123))  # other permutations/weights
    g.load_state_dict(blob)
    Z = np.random.default_rng(5).standard_normal((20, 6))
    assert np.array_equal(g.forward(X), f.forward(X))
    assert np.array_equal(g.inverse(Z), f.inverse(Z))
    assert np.array_equal(g.log_prob(X), f.log_prob(X))
    # the Adam state travels too: training on continues identically
    f.fit(X, 10, rng=np.random.default_rng(2))
    g.fit(X, 10, rng=np.random.default_rng(2))
    assert np.array_equal(g.forward(X), f.forward(X))
    with pytest.raises(ValueError, match="hidden"):
        RealNVP(6, hidden=8).load_state_dict(state)


def test_same_seed_same_weights_other_seed_differs():
    X = banana(400, 4)

    def trained(seed):
        f = RealNVP(4, hidden=16, rng=np.random.default_rng(seed))
        f.fit(X, 30, batch_size=64, rng=np.random.default_rng(seed))
        return f.state_dict()

    a, b, c = trained(0), trained(0), trained(1)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not np.array_equal(a["layer0.W2"], c["layer0.W2"])


def test_bad_input_is_a_clear_error():
    f = RealNVP(3)
    X = banana(20, 3)
    bad = X.copy()
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        f.fit(bad, 5)
    assert not f.fitted  # nothing was changed
    with pytest.raises(ValueError, match="NaN"):
        f.forward(bad)
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        f.forward(np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        f.inverse(np.zeros((2, 2, 3)))
    with pytest.raises(ValueError, match="steps"):
        f.fit(X, -1)
    with pytest.raises(ValueError, match="dim"):
        RealNVP(1)
    with pytest.raises(ValueError, match="n_layers"):
        RealNVP(3, n_layers=0)


def test_lap3_with_realnvp_latent_runs_and_improves():
    """LaP3 searching in the flow's latent beats random search given twice its budget, on 20
    paired seeds, and a rerun gives the same result."""
    flow = {"sampling_latent": "realnvp", "flow_steps": 20, "flow_hidden": 16}
    best = best_values("lap3", BUDGET, **PAIRED, **ACTIVE, **flow)
    assert_beats(best, random_search_2x())
    assert best_values("lap3", BUDGET, seeds=[3], **PAIRED, **ACTIVE, **flow)[0] == best[3]


def test_lap3_refits_the_flow_and_restarts_cma_runs():
    opt = make_optimizer("lap3", Space.gaussian(np.zeros(6), 2.0), seed=2, **FLOW)
    run(opt, sphere, 12, q=3)
    fs = opt.flow_sampler
    assert fs is not None and fs is opt.sampler and fs.flow.fitted
    assert fs.n_refits == opt._epoch >= 2
    assert fs.flow._adam_t == 20 * fs.n_refits
    opt.rebuild()
    assert fs.inner.streams == {}
    X = opt.ask(4)
    assert X.shape == (4, 6) and np.isfinite(X).all()


@pytest.mark.parametrize("space", [Space.box(-5, 5, dim=4), Space.gaussian(np.zeros(4), 2.0)],
                         ids=["box", "gaussian"])
def test_lap3_realnvp_is_reproducible_and_resumes_exactly(space):
    def opt(seed):
        return make_optimizer("lap3", space, seed=seed, **FLOW)

    a = run(opt(3), ackley, 20)
    b = run(opt(3), ackley, 20)
    c = run(opt(4), ackley, 20)
    assert np.array_equal(a.store.X, b.store.X)
    assert not np.array_equal(a.store.X, c.store.X)
    if space.bounded:
        assert (a.store.X >= space.lower).all() and (a.store.X <= space.upper).all()
    ref = run(opt(1), ackley, 15)
    ref.ask(2)  # a pending ask, lost in the resumed run as in the reference
    run(ref, ackley, 15)
    half = run(opt(1), ackley, 15)
    half.ask(2)
    state = half.state_dict()
    blob = json.dumps({k: (v.tolist() if isinstance(v, np.ndarray) else v)
                       for k, v in state.items()})
    restored = Optimizer.from_state_dict(json.loads(blob))
    assert isinstance(restored, type(half)) and restored.n_pending == 2
    run(restored, ackley, 15)
    assert np.array_equal(restored.store.X, ref.store.X)
    assert restored.best_value == ref.best_value


def test_flow_latents_follow_a_leaf_that_grows_between_rebuilds():
    """With grow_leaves (the paper preset) a leaf's rows grow within an epoch: the z handed to
    the inner sampler always matches the leaf's X row for row (a stale cache crashed table 19)."""
    opt = make_optimizer("lap3", Space.gaussian(np.zeros(4), 2.0), seed=0, grow_leaves=True,
                         warm_start="cma", **{**FLOW, "repartition_every": 15})
    fs = opt.flow_sampler
    seen = []
    inner_propose = fs.inner.propose

    def spy(ctx, n):
        assert np.allclose(ctx.X, fs.flow.forward(opt.store.X[ctx.indices]))
        seen.append(len(ctx.X))
        return inner_propose(ctx, n)

    fs.inner.propose = spy
    run(opt, sphere, 40, q=1)
    assert seen and max(seen) > min(seen)  # a leaf did grow


def test_realnvp_with_region_restriction():
    opt = make_optimizer("lamcts", Space.box(-5, 5, dim=3), seed=0, n_init=10,
                         repartition_every=10, leaf_size=8, sampling_latent="realnvp",
                         flow_steps=20, flow_hidden=16)
    inside = []
    for _ in range(40):
        X = opt.ask(1)
        if opt.tree is not None and opt.last_path:
            inside.append(bool(opt.tree.contains(opt.last_path[-1], X)[0]))
        opt.tell(X, ackley(X))
    assert inside and np.mean(inside) > 0.9


@pytest.mark.parametrize("opts, match", [
    ({"sampling_latent": "flow"}, "sampling_latent"),
    ({"flow_layers": 0}, "flow_layers"),
    ({"flow_hidden": 0}, "flow_hidden"),
    ({"flow_steps": -1}, "flow_steps"),
    ({"flow_max_samples": 1}, "flow_max_samples"),
    ({"flow_steps": 2.5}, "flow_steps"),
])
def test_bad_flow_options_name_the_field(opts, match):
    with pytest.raises(ValueError, match=match):
        make_optimizer("lap3", Space.box(-1, 1, dim=3), **opts)


def test_flow_sampler_subsamples_and_skips_non_finite_rows():
    flow = RealNVP(3, hidden=8)
    inner = lap3.samplers.UniformSampler(FlowSampler.latent_space(3), np.random.default_rng(0))
    fs = FlowSampler(inner, flow, np.random.default_rng(1), steps=3, max_samples=50)
    X = banana(200, 3)
    X[0, 0] = np.inf
    fs.refit(X)
    assert flow.fitted and np.isfinite(flow.mu).all() and flow._adam_t == 3


@pytest.mark.parametrize("dim", [720])
def test_rebuild_and_refit_cost_at_planning_dimension(dim):
    opt = make_optimizer("lap3", Space.gaussian(np.zeros(dim), 1.0), seed=0,
                         sampling_latent="realnvp")
    X = np.random.default_rng(0).standard_normal((300, dim))
    opt.tell(X, sphere(X))
    opt.rebuild()  # first fit (standardisation)
    t0 = time.perf_counter()
    opt.rebuild()
    t_rebuild = time.perf_counter() - t0
    t0 = time.perf_counter()
    assert opt.flow_sampler is not None
    opt.flow_sampler.refit(opt.store.X)
    t_refit = time.perf_counter() - t0
    print(f"\nD={dim}, n=300: rebuild+refit {t_rebuild:.3f} s, refit alone {t_refit:.3f} s")
    Xa = opt.ask(8)
    assert Xa.shape == (8, dim) and np.isfinite(Xa).all()
