"""Paired comparisons against random search with twice the budget.

An "it improves" test that plain random search passes pins nothing down. These helpers run LaP3
and random search with the same seeds, random search with twice LaP3's budget, and require LaP3
to win on most seeds and by a clear margin in the median.

The problem: Ackley shifted off the box centre (so no symmetry helps) in 5-D, a multimodal
function whose basin around the optimum must be found and then refined. LaP3 beats both
baselines there: at 100 evaluations the median best over the 20 seeds is 3.5 for LaP3
(defaults, or :data:`ACTIVE`), 4.1 for plain CMA-ES and 5.3 for random search with 200
evaluations. Settings are small (100 evaluations in batches of 20) so that 20 seeds of one
configuration cost 0.5-2 s of CPU.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

import lap3

SHIFT = np.array([1.3, -2.1, 0.7, 2.6, -1.4, -0.4, 1.9, -2.7, 0.3, 2.2])
BOUNDS = (-5.0, 5.0)
DIM = 5
BUDGET = 100
BATCH = 20
SEEDS = range(20)
PAIRED = {"n_init": 20, "repartition_every": 40, "leaf_size": 16}
"""LaP3 settings of the paired runs (two tree builds: after the initial design and at 60)."""
ACTIVE = {"persist": False, "cp": 0.5, "sigma_mult": 1.0, "first_from_prior": False, "stall": 0,
          "polish": 0.0}
"""Options under which the tree steers the search: the paper's fresh warm-started CMA-ES per
selection (the paper's step, multiplier 1; with ``persist`` runs start in the best leaf and
never retire, as the paper's), a Cp at which the UCB explores, and no final polish run (it
would spend the last half outside the tree). Under the
defaults (Cp 0, a persistent CMA-ES run from the prior) most tree and UCB options leave such a
short run bit-identical, so comparing them would test one configuration many times."""


def shifted_ackley(X: np.ndarray) -> np.ndarray:
    """Ackley with its optimum (value 0) at SHIFT, vectorised over rows."""
    X = np.atleast_2d(X)
    Y = X - SHIFT[: X.shape[1]]
    return (-20 * np.exp(-0.2 * np.sqrt((Y**2).mean(1))) - np.exp(np.cos(2 * np.pi * Y).mean(1))
            + 20 + np.e)


def best_values(method: str, budget: int, seeds: Iterable[int] = SEEDS, fun=shifted_ackley,
                bounds: Any = BOUNDS, dim: int | None = DIM, batch_size: int = BATCH,
                **options: Any) -> np.ndarray:
    """Best value found by ``method`` on each seed."""
    out = []
    for s in seeds:
        res = lap3.minimize(fun, bounds, budget, method=method, seed=s, dim=dim,
                            vectorized=True, batch_size=batch_size, **options)
        assert res.nfev == budget
        out.append(res.fun)
    return np.array(out)


def random_search_2x(budget: int = BUDGET, seeds: Iterable[int] = SEEDS, fun=shifted_ackley,
                     bounds: Any = BOUNDS, dim: int | None = DIM, **space: Any) -> np.ndarray:
    """Random search with twice ``budget`` (one vectorised batch per seed)."""
    return best_values("random", 2 * budget, seeds, fun, bounds, dim, batch_size=2 * budget,
                       **space)


def assert_beats(best: np.ndarray, baseline: np.ndarray, min_wins: int = 16,
                 max_median_ratio: float = 0.85) -> None:
    """``best`` (lower is better) wins on at least ``min_wins`` paired seeds (of 20: a sign
    test at p < 0.01) and its median is at most ``max_median_ratio`` of the baseline's."""
    wins = int((best < baseline).sum())
    ratio = float(np.median(best) / np.median(baseline))
    assert wins >= min_wins and ratio <= max_median_ratio, (
        f"wins {wins}/{len(best)} (need {min_wins}), median {np.median(best):.4g} vs "
        f"random search 2x {np.median(baseline):.4g} (ratio {ratio:.3f}, need <= "
        f"{max_median_ratio})")
