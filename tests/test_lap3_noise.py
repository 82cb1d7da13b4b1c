"""LaP3 with iCEM's coloured noise in the initial design and the leaf's warm starts."""

import numpy as np
import pytest

import lap3
from lap3 import Space
from lap3.samplers import CMAESSampler, LeafContext, warm_start
from lap3.samplers.noise import colored_noise, sequence_noise

H, A = 60, 2


def lag1(U: np.ndarray) -> float:
    """Correlation of consecutive steps of channel 0 over (n, H, A) sequences."""
    return float(np.corrcoef(U[:, :-1, 0].ravel(), U[:, 1:, 0].ravel())[0, 1])


def cross(U: np.ndarray) -> float:
    """Correlation of the two channels at the same step: about 0 when the noise is coloured
    along the plan's time axis, high when it is coloured along the flattened vector."""
    return float(np.corrcoef(U[:, :, 0].ravel(), U[:, :, 1].ravel())[0, 1])


def test_white_sequence_noise_is_the_generators_own_draws():
    a = sequence_noise(np.random.default_rng(3), 0.0, 5, 12, 6)
    b = np.random.default_rng(3).standard_normal((5, 12))
    np.testing.assert_array_equal(a, b)


def test_sequence_noise_is_coloured_noise_in_the_planners_layout():
    a = sequence_noise(np.random.default_rng(4), 2.0, 7, H * A, H)
    b = colored_noise(np.random.default_rng(4), 2.0, 7, H, A).reshape(7, H * A)
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="horizon"):
        sequence_noise(np.random.default_rng(0), 2.0, 2, 10, 3)


def test_initial_design_is_coloured_and_keeps_the_prior_scale():
    sp = Space.gaussian(np.zeros(H * A), 8.0)
    for beta, low, high in ((0.0, -0.05, 0.05), (2.0, 0.9, 1.0)):
        opt = lap3.make_optimizer("lap3", sp, seed=0, n_init=400, noise_beta=beta, horizon=H)
        X = opt.ask(400)
        assert X.std() == pytest.approx(8.0, rel=0.05)  # sigma0 * unit-variance noise
        assert low < lag1(X.reshape(400, H, A)) < high
        assert abs(cross(X.reshape(400, H, A))) < 0.1


def test_warm_start_draws_are_coloured_around_the_leafs_mean():
    sp = Space.gaussian(np.zeros(H * A), 8.0)
    rng = np.random.default_rng(1)
    Xl = rng.normal(0, 3.0, (30, H * A))
    util = -np.arange(30.0)
    ctx = LeafContext((0,), 1, np.arange(30), Xl, util, None)
    mean, sigma = warm_start(Xl, util, 20, 1.0, 1.0, 8.0)
    got = {}
    for beta in (0.0, 2.0):
        s = CMAESSampler(sp, np.random.default_rng(2), persist=False, sigma_min=1.0,
                         noise_beta=beta, horizon=H)
        X, toks = s.propose(ctx, 500)
        assert toks == [None] * 500
        E = (X - mean) / sigma
        assert E.std() == pytest.approx(1.0, rel=0.05)
        got[beta] = lag1(E.reshape(500, H, A))
        assert abs(cross(E.reshape(500, H, A))) < 0.1
    assert abs(got[0.0]) < 0.05 and got[2.0] > 0.9


def test_planner_gives_lap3_the_plans_horizon():
    p = lap3.Planner("lap3", horizon=H, action_dim=A, evaluate=lambda s, U: -np.abs(U).sum((1, 2)),
                     budget=40, seed=0, noise_beta=2.0, n_init=20)
    assert p.new_optimizer().config.horizon == H
    assert p.plan(None).shape == (H, A)


@pytest.mark.parametrize("opts, match", [({"noise_beta": 5.0}, "noise_beta"),
                                         ({"noise_beta": -1.0}, "noise_beta"),
                                         ({"horizon": 0}, "horizon"),
                                         ({"noise_beta": 2.0, "horizon": 7}, "divide"),
                                         ({"noise_beta": 1.0, "sampler": "turbo"}, "turbo")])
def test_bad_noise_options_are_named(opts, match):
    with pytest.raises(ValueError, match=match):
        lap3.make_optimizer("lap3", Space.gaussian(np.zeros(12), 1.0), seed=0, **opts).ask(1)


def test_coloured_lap3_is_reproducible():
    sp = Space.gaussian(np.zeros(H * A), 8.0)

    def run() -> np.ndarray:
        opt = lap3.make_optimizer("lap3", sp, seed=5, noise_beta=2.0, horizon=H, n_init=20,
                                  persist=False, repartition_every=20)
        for _ in range(4):
            X = opt.ask(20)
            opt.tell(X, np.abs(X).sum(1))
        return opt.ask(20)

    np.testing.assert_array_equal(run(), run())


def test_lap3_gives_its_sampler_the_colour_and_the_horizon():
    sp = Space.gaussian(np.zeros(H * A), 8.0)
    opt = lap3.make_optimizer("lap3", sp, seed=3, noise_beta=2.0, horizon=H, n_init=20,
                              repartition_every=20, persist=False)
    X = opt.ask(20)
    opt.tell(X, np.abs(X).sum(1))
    R = []
    for _ in range(10):  # each ask: one leaf's warm start, so the batch shares one mean
        C = opt.ask(40)
        opt.tell(C, np.abs(C).sum(1))
        R.append(C - C.mean(0))
    U = np.concatenate(R).reshape(-1, H, A)
    assert lag1(U) > 0.8 and abs(cross(U)) < 0.1
