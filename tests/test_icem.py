"""iCEM: coloured noise, elite retention, momentum, population decay."""

import numpy as np
import pytest

import lap3
from lap3 import Space
from lap3.optimizers.icem import colored_noise
from lap3.registry import make_optimizer

from .conftest import sphere


@pytest.mark.parametrize("steps", [2, 3, 40, 41])
def test_colored_noise_has_unit_variance_and_gets_smoother_with_beta(steps):
    rng = np.random.default_rng(0)
    corr = []
    for beta in (0.0, 1.0, 2.0):
        e = colored_noise(rng, beta, 6000, steps, 2)
        assert e.shape == (6000, steps, 2)
        assert e.var() == pytest.approx(1.0, abs=0.05)
        corr.append(np.corrcoef(e[:, :-1, 0].ravel(), e[:, 1:, 0].ravel())[0, 1])
    if steps >= 40:
        assert corr[0] < 0.05 < corr[1] < corr[2]


def test_candidates_follow_the_sequence_layout():
    opt = make_optimizer("icem", Space.gaussian(np.zeros(40), 1.0), seed=0, horizon=20,
                         popsize=500)
    U = opt.ask(500).reshape(500, 20, 2)  # (H, A) row-major, as the Planner flattens
    lag1 = np.corrcoef(U[:, :-1, 0].ravel(), U[:, 1:, 0].ravel())[0, 1]
    cross = np.corrcoef(U[:, :, 0].ravel(), U[:, :, 1].ravel())[0, 1]
    assert lag1 > 0.7 and abs(cross) < 0.1


def test_elites_are_retained_and_population_decays():
    sp = Space.box(-5, 5, dim=3)
    opt = make_optimizer("icem", sp, seed=1, popsize=40, elite_frac=0.25, keep_elites=0.5,
                         pop_decay=2.0, min_popsize=10, noise_beta=0.0)
    sizes = []
    for _ in range(4):
        n = opt._generation_size(opt._next_gen)
        sizes.append(n)
        X = opt.ask(n)
        opt.tell(X, sphere(X))
    assert sizes == [40, 20, 10, 10]
    assert opt._kept.size == 5  # half of the 10 elites
    kept_vals = opt.store.values[opt._kept]
    assert np.all(kept_vals <= np.sort(opt.store.values)[9] + 1e-12)  # among the best so far


def test_icem_beats_random_search_with_twice_the_budget_and_bad_options():
    wins = 0
    for seed in range(4):
        a = lap3.minimize(sphere, (-5, 5), 600, method="icem", dim=6, seed=seed,
                          vectorized=True, popsize=50)
        b = lap3.minimize(sphere, (-5, 5), 1200, method="random", dim=6, seed=seed,
                          vectorized=True)
        wins += a.fun < b.fun
    assert wins >= 3
    for bad, match in (({"noise_beta": -1}, "noise_beta"), ({"keep_elites": 2}, "keep_elites"),
                       ({"pop_decay": 0.5}, "pop_decay"), ({"horizon": 0}, "horizon"),
                       ({"min_popsize": 1}, "min_popsize")):
        with pytest.raises(ValueError, match=match):
            make_optimizer("icem", Space.box(-1, 1, dim=4), **bad)
    with pytest.raises(ValueError, match="does not divide"):
        make_optimizer("icem", Space.box(-1, 1, dim=5), horizon=2)
