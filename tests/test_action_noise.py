"""The AR(1) action coordinates and the planner's action_corr option."""

from __future__ import annotations

import numpy as np
import pytest

from lap3 import Planner
from lap3.planning.action_noise import AR1Actions


def test_ar1_matches_recursion_and_inverts() -> None:
    rng = np.random.default_rng(0)
    basis = AR1Actions(horizon=7, action_dim=2, rho=0.8)
    U = rng.normal(size=(3, 14))
    A = basis.to_actions(U)
    u = U.reshape(3, 7, 2)
    ref = np.empty_like(u)
    ref[:, 0] = u[:, 0]
    for t in range(1, 7):
        ref[:, t] = 0.8 * ref[:, t - 1] + np.sqrt(1 - 0.64) * u[:, t]
    assert A.shape == (3, 7, 2) and np.allclose(A, ref)
    assert np.allclose(basis.to_coords(A), U)
    assert np.allclose(basis.to_actions(U[0]), A[:1])  # one flat plan


def test_ar1_keeps_marginal_variance_and_correlates() -> None:
    basis = AR1Actions(horizon=50, action_dim=1, rho=0.9)
    A = basis.to_actions(np.random.default_rng(1).normal(0, 8, (4000, 50)))[..., 0]
    assert np.allclose(A.std(axis=0), 8, rtol=0.08)
    lag1 = np.mean([np.corrcoef(A[:, t], A[:, t + 1])[0, 1] for t in range(49)])
    assert abs(lag1 - 0.9) < 0.02


def test_rho_zero_is_identity() -> None:
    U = np.arange(12.0).reshape(2, 6)
    basis = AR1Actions(3, 2, 0.0)
    assert np.array_equal(basis.to_actions(U).reshape(2, 6), U)
    assert np.array_equal(basis.to_coords(U), U)


@pytest.mark.parametrize("kw, match", [({"rho": 1.0}, "rho"), ({"rho": -0.1}, "rho"),
                                        ({"rho": "0.5"}, "rho"), ({"horizon": 0}, "horizon")])
def test_bad_options(kw: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        AR1Actions(**{"horizon": 3, "action_dim": 2, **kw})


def test_bad_shape() -> None:
    with pytest.raises(ValueError, match="U: expected shape"):
        AR1Actions(3, 2, 0.5).to_actions(np.zeros((2, 5)))


def test_planner_searches_correlated_coordinates_but_speaks_actions() -> None:
    seen: list[np.ndarray] = []

    def evaluate(state: object, seqs: np.ndarray) -> np.ndarray:
        seen.append(seqs.copy())
        return -((seqs - 0.5) ** 2).sum(axis=(1, 2))

    p = Planner("cmaes", horizon=6, action_dim=2, evaluate=evaluate, budget=60, sigma0=1.0, seed=0,
                action_corr=0.9)
    plan = p.plan(None)
    allseqs = np.concatenate(seen)
    best = allseqs[np.argmax(evaluate(None, allseqs))]
    assert np.allclose(plan, best)
    # A warm start given in actions is the prior's centre in coordinates, evaluated first.
    seen.clear()
    p.plan(None, warm_start=plan)
    assert np.allclose(seen[0][0], plan)
    with pytest.raises(ValueError, match="rho"):
        Planner("cmaes", horizon=6, action_dim=2, evaluate=evaluate, action_corr=1.5)
