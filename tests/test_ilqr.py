"""iLQR baseline (appendix G): exactness on LQ problems, descent on a nonlinear toy, nav adapter."""

from __future__ import annotations

import numpy as np
import pytest

from lap3.envs.nav.sim import NavSim
from lap3.planning.ilqr import ILQRConfig, NavILQRCost, fd_grad_hess, fd_jacobian, ilqr, ilqr_plan

# -- a linear-quadratic problem: 2-D double integrator tracking a target ---------------------
DT, H = 0.1, 25
A = np.array([[1, 0, DT, 0], [0, 1, 0, DT], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
B = np.array([[0.5 * DT**2, 0], [0, 0.5 * DT**2], [DT, 0], [0, DT]])
Q = np.diag([1.0, 2.0, 0.1, 0.1])
R = np.diag([0.1, 0.3])
QF = np.diag([50.0, 40.0, 5.0, 5.0])
TARGET = np.array([1.0, -2.0, 0.0, 0.0])
X0 = np.array([0.3, 0.5, -1.0, 0.2])


def lin_step(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    return x @ A.T + u @ B.T


def lq_stage(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    d = x - TARGET
    return 0.5 * np.einsum("bi,ij,bj->b", d, Q, d) + 0.5 * np.einsum("bi,ij,bj->b", u, R, u)


def lq_terminal(x: np.ndarray) -> np.ndarray:
    d = x - TARGET
    return 0.5 * np.einsum("bi,ij,bj->b", d, QF, d)


def lq_optimum() -> tuple[np.ndarray, float]:
    """The exact minimiser over the stacked actions: x_t = A^t x0 + sum_s A^(t-1-s) B u_s."""
    n, m = B.shape
    Phi = np.zeros((H + 1, n, n))
    Gam = np.zeros((H + 1, n, H * m))
    Phi[0] = np.eye(n)
    for t in range(H):
        Phi[t + 1] = A @ Phi[t]
        Gam[t + 1] = A @ Gam[t]
        Gam[t + 1][:, t * m:(t + 1) * m] = B
    Hess = np.kron(np.eye(H), R)
    grad = np.zeros(H * m)
    for t in range(H + 1):
        W = QF if t == H else Q
        c = Phi[t] @ X0 - TARGET
        Hess += Gam[t].T @ W @ Gam[t]
        grad += Gam[t].T @ W @ c
    U = np.linalg.solve(Hess, -grad).reshape(H, m)
    X = np.empty((H + 1, n))
    X[0] = X0
    for t in range(H):
        X[t + 1] = A @ X[t] + B @ U[t]
    J = float(lq_stage(X[:-1], U).sum() + lq_terminal(X[-1:])[0])
    return U, J


def test_lq_matches_analytic_solution_in_one_newton_step() -> None:
    U_star, J_star = lq_optimum()
    res = ilqr(lin_step, X0, np.zeros((H, 2)), lq_stage, lq_terminal)
    assert res.converged
    assert res.n_iter <= 2  # one exact step, then the check that nothing is left to gain
    np.testing.assert_allclose(res.U, U_star, atol=1e-6, rtol=0)
    assert res.cost == pytest.approx(J_star, rel=1e-9)
    one = ilqr(lin_step, X0, np.zeros((H, 2)), lq_stage, lq_terminal, ILQRConfig(max_iter=1))
    np.testing.assert_allclose(one.U, U_star, atol=1e-6, rtol=0)
    assert len(one.costs) == 2 and one.costs[1] == pytest.approx(J_star, rel=1e-9)


def test_lq_gains_match_riccati() -> None:
    res = ilqr(lin_step, X0, np.zeros((H, 2)), lq_stage, lq_terminal)
    P = QF
    for t in range(H - 1, -1, -1):  # textbook discrete-time Riccati recursion
        K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        P = Q + A.T @ P @ A + A.T @ P @ B @ K
        np.testing.assert_allclose(res.K[t], K, atol=1e-6)


def test_model_counts() -> None:
    cfg = ILQRConfig(max_iter=1)
    res = ilqr(lin_step, X0, np.zeros((H, 2)), lq_stage, lq_terminal, cfg)
    n, m = B.shape
    # initial rollout + one batched Jacobian call + one batched line search over all alphas
    assert res.model_steps == H + 2 * H * (n + m) + H * len(cfg.alphas)
    assert res.model_calls == H + 1 + H


def test_finite_differences_exact_on_polynomials() -> None:
    rng = np.random.default_rng(0)
    M = rng.normal(size=(3, 5))
    Z = rng.normal(size=(7, 5))
    np.testing.assert_allclose(fd_jacobian(lambda P: P @ M.T, Z, 1e-5), np.broadcast_to(M, (7, 3, 5)),
                               atol=1e-8)
    S = rng.normal(size=(5, 5))
    S = S + S.T
    b = rng.normal(size=5)
    g, Hs = fd_grad_hess(lambda P: 0.5 * np.einsum("bi,ij,bj->b", P, S, P) + P @ b, Z, 1e-3)
    np.testing.assert_allclose(g, Z @ S + b, atol=1e-7)
    np.testing.assert_allclose(Hs, np.broadcast_to(S, (7, 5, 5)), atol=1e-5)


# -- a nonlinear toy: a unicycle driving to a pose ----------------------------------------------
def unicycle(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    px, py, th = x[:, 0], x[:, 1], x[:, 2]
    v, w = u[:, 0], u[:, 1]
    return np.stack([px + 0.1 * v * np.cos(th), py + 0.1 * v * np.sin(th), th + 0.1 * w], axis=1)


def test_nonlinear_cost_decreases_monotonically() -> None:
    goal = np.array([1.0, 1.0, 0.0])
    res = ilqr(unicycle, np.zeros(3), np.full((40, 2), 0.1),
               lambda x, u: 0.005 * (u * u).sum(axis=1),
               lambda x: 50.0 * ((x - goal) ** 2).sum(axis=1), ILQRConfig(max_iter=60))
    c = np.asarray(res.costs)
    assert np.all(np.diff(c) < 0)
    assert c[-1] < 0.01 * c[0]
    assert np.linalg.norm(res.X[-1] - goal) < 0.05
    assert np.isfinite(res.U).all()


def test_bad_inputs_raise() -> None:
    with pytest.raises(ValueError, match="x0"):
        ilqr(lin_step, np.zeros((2, 2)), np.zeros((H, 2)), lq_stage, lq_terminal)
    with pytest.raises(ValueError, match="U0"):
        ilqr(lin_step, X0, np.zeros(H), lq_stage, lq_terminal)
    with pytest.raises(ValueError, match="finite"):
        ilqr(lin_step, X0, np.full((H, 2), np.nan), lq_stage, lq_terminal)
    with pytest.raises(ValueError, match="step"):
        ilqr(lambda x, u: x[:, :2], X0, np.zeros((H, 2)), lq_stage, lq_terminal)
    with pytest.raises(ValueError, match="terminal_cost"):
        ilqr(lin_step, X0, np.zeros((H, 2)), lq_stage, lambda x: np.zeros((len(x), 2)))
    for bad in (dict(max_iter=0), dict(tol=-1.0), dict(mu_factor=1.0), dict(alphas=()), dict(fd_eps=0.0)):
        with pytest.raises(ValueError):
            ILQRConfig(**bad)  # type: ignore[arg-type]


# -- the navigation adapter --------------------------------------------------------------------
def test_nav_plan_finite_and_deterministic() -> None:
    cfg = ILQRConfig(max_iter=3)
    plan, info = ilqr_plan("FourRooms", 0, config=cfg)
    plan2, info2 = ilqr_plan("FourRooms", 0, config=cfg)
    assert plan.shape == (250, 2) and np.isfinite(plan).all()
    np.testing.assert_array_equal(plan, plan2)
    assert info["cost"] == info2["cost"] and info["model_steps"] == info2["model_steps"]
    assert info["model_steps"] > 0 and info["rollouts"] == info["model_steps"] / 250
    assert info["costs"][-1] <= info["costs"][0]
    assert set(info) >= {"success", "return", "end_t", "iterations", "converged", "message", "wall_time"}
    prior, _ = ilqr_plan("FourRooms", 0, init="prior", config=ILQRConfig(max_iter=1))
    assert not np.array_equal(prior, plan)


def test_nav_model_is_the_simulator() -> None:
    """The model's trajectory is the simulator's, collisions and the early end included."""
    plan, info = ilqr_plan("MazeS3", 0)
    sim = NavSim.from_task("MazeS3", 0)
    ro = sim.rollout(sim.initial_state(), plan[None])
    np.testing.assert_array_equal(info["states"], ro.positions[0])
    assert info["success"] == 1.0 and ro.end_t[0] < 216  # a straight corridor: iLQR can solve it
    assert info["return"] == pytest.approx(float(ro.returns[0]))


def test_nav_cost_uses_the_closest_box() -> None:
    cost = NavILQRCost(np.array([[0.0, 0.0], [3.0, 0.0]]))
    np.testing.assert_allclose(cost.terminal(np.array([[1.0, 0.0], [2.5, 0.0]])), [0.5, 0.125])


def test_nav_bad_arguments() -> None:
    with pytest.raises(ValueError, match="task"):
        ilqr_plan("Maze", 0)
    with pytest.raises(ValueError, match="init"):
        ilqr_plan("MazeS3", 0, init="ones")
    with pytest.raises(ValueError, match="init_sigma"):
        ilqr_plan("MazeS3", 0, init="prior", init_sigma=0.0)
