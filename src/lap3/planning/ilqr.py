"""iLQR, the gradient-based trajectory baseline of appendix G, and its navigation adapter.

Appendix G: "iLQR. A gradient-based optimization method for continuously optimizing the planned
trajectory, which we run to convergence. It cannot easily escape local optima. As the performance
was relatively insensitive to hyperparameters, we did not systematically tune." (Table 5: 3.1 /
0.8 / 1.6 % success on MazeS3 / FourRooms / SelectObj.)

:func:`ilqr` is a generic iterative LQR (Li & Todorov 2004; regularisation and line search as in
Tassa, Erez & Todorov 2012) for a batched discrete-time model ``step(states (B, n), actions (B, m))
-> states (B, n)`` and the cost ``J = sum_t l(x_t, u_t) + l_f(x_H)``:

* derivatives by central finite differences, batched: the model's Jacobians at all H time steps
  come from ONE call of 2 H (n + m) rows, the costs' gradients and Hessians from one call each
  (exact for linear models and quadratic costs, up to rounding);
* backward pass with Levenberg-Marquardt regularisation ``Q_uu + mu I`` (mu raised when Q_uu is
  not positive definite or the line search fails, lowered after a success; Tassa's schedule), with
  the value-function update that stays consistent under regularisation (Tassa et al., eq. 11);
* forward pass ``u = u_bar + alpha k + K (x - x_bar)`` through the model itself, all step lengths
  alpha at once (one batched rollout), taking the largest alpha whose actual/expected reduction
  ratio exceeds ``armijo``;
* stop when an accepted step changes J by less than ``tol`` relative, when the expected reduction
  is below that, at ``max_iter``, or when mu exceeds ``mu_max``.

:func:`ilqr_plan` applies it to a navigation episode (appendix H.1): the state is the agent position,
the model is the simulator's own move-or-reject rule (:func:`lap3.tasks.nav_policy.nav_transition`,
collisions honoured exactly, and a reached goal absorbing as the episode's early end), the cost
the squared terminal distance to the goal plus a tiny action regulariser.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lap3.tasks.nav import ALL_NAV_TASKS
from lap3.tasks.nav_policy import nav_transition

FloatArray = NDArray[np.float64]
StepFn = Callable[[FloatArray, FloatArray], FloatArray]
StageCost = Callable[[FloatArray, FloatArray], FloatArray]
TerminalCost = Callable[[FloatArray], FloatArray]


@dataclass(frozen=True)
class ILQRConfig:
    """Options of :func:`ilqr`.

    Attributes:
        max_iter: Iteration cap (an iteration = derivatives, backward pass, line search).
        tol: Convergence: relative cost change of an accepted step (or relative expected
            reduction) below this.
        mu_init: Initial Levenberg-Marquardt regularisation (0: plain Newton steps first).
        mu_min: Smallest non-zero mu; a decrease below it sets mu to 0 (Tassa et al.).
        mu_max: Give up (stop) when mu would exceed this.
        mu_factor: Base factor of mu's multiplicative schedule (Tassa's Delta_0).
        alphas: Line-search step lengths, largest first (all tried in one batched rollout).
        armijo: Accept a step when actual / expected reduction exceeds this.
        fd_eps: Relative finite-difference step for the model's Jacobians
            (h_i = fd_eps (1 + |z_i|), central differences).
        cost_eps: Relative finite-difference step for the cost gradients and Hessians.
    """

    max_iter: int = 100
    tol: float = 1e-6
    mu_init: float = 0.0
    mu_min: float = 1e-6
    mu_max: float = 1e10
    mu_factor: float = 2.0
    alphas: tuple[float, ...] = tuple(float(a) for a in 10.0 ** np.linspace(0.0, -3.0, 11))
    armijo: float = 1e-4
    fd_eps: float = 1e-6
    cost_eps: float = 1e-4

    def __post_init__(self) -> None:
        if isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int) or self.max_iter < 1:
            raise ValueError(f"max_iter: expected an integer >= 1, got {self.max_iter!r}")
        for name in ("tol", "mu_init", "mu_min", "armijo"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and np.isfinite(v) and v >= 0):
                raise ValueError(f"{name}: expected a finite number >= 0, got {v!r}")
        for name in ("mu_max", "fd_eps", "cost_eps"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and np.isfinite(v) and v > 0):
                raise ValueError(f"{name}: expected a finite number > 0, got {v!r}")
        if not (isinstance(self.mu_factor, int | float) and self.mu_factor > 1):
            raise ValueError(f"mu_factor: expected a number > 1, got {self.mu_factor!r}")
        a = np.asarray(self.alphas, dtype=float)
        if a.ndim != 1 or len(a) == 0 or not np.all((a > 0) & np.isfinite(a)):
            raise ValueError(f"alphas: expected a non-empty sequence of positive step lengths, "
                             f"got {self.alphas!r}")


@dataclass
class ILQRResult:
    """Outcome of :func:`ilqr`.

    Attributes:
        U: Optimised actions, (H, m).
        X: Their states x_0 .. x_H under the model, (H + 1, n).
        cost: J(U).
        costs: J after each accepted iteration, the initial cost first.
        K: Feedback gains of the last backward pass, (H, m, n).
        k: Feed-forward terms of the last backward pass, (H, m).
        n_iter: Iterations run.
        converged: Whether the tolerance was met (not the iteration cap or mu limit).
        message: Why it stopped.
        model_calls: Calls of ``step``.
        model_steps: Transitions simulated (rows over all calls).
        mu: Final regularisation.
    """

    U: FloatArray
    X: FloatArray
    cost: float
    costs: list[float]
    K: FloatArray
    k: FloatArray
    n_iter: int
    converged: bool
    message: str
    model_calls: int
    model_steps: int
    mu: float


class _CountingModel:
    """Wraps ``step`` to check shapes and count calls and transitions."""

    def __init__(self, step: StepFn, n: int) -> None:
        self.step, self.n, self.calls, self.rows = step, n, 0, 0

    def __call__(self, x: FloatArray, u: FloatArray) -> FloatArray:
        out = np.asarray(self.step(x, u), dtype=np.float64)
        if out.shape != (len(x), self.n):
            raise ValueError(f"step: expected next states of shape ({len(x)}, {self.n}), got {out.shape}")
        self.calls += 1
        self.rows += len(x)
        return out


def _values(f: Callable[..., Any], *args: FloatArray, name: str) -> FloatArray:
    v = np.asarray(f(*args), dtype=np.float64)
    n = len(args[0])
    if v.shape != (n,):
        raise ValueError(f"{name}: expected costs of shape ({n},), got {v.shape}")
    return v


def fd_jacobian(f: Callable[[FloatArray], FloatArray], Z: FloatArray, eps: float) -> FloatArray:
    """Central-difference Jacobians of a batched map at N points in one call.

    Args:
        f: Maps (M, d) to (M, p), row by row.
        Z: Points (N, d).
        eps: Relative step: h_i = eps (1 + |z_i|).

    Returns:
        (N, p, d) Jacobians.
    """
    N, d = Z.shape
    h = eps * (1.0 + np.abs(Z))  # (N, d)
    E = np.eye(d)
    P = np.concatenate([Z[:, None, :] + h[:, :, None] * E, Z[:, None, :] - h[:, :, None] * E], axis=1)
    out = f(P.reshape(N * 2 * d, d)).reshape(N, 2, d, -1)
    J: FloatArray = ((out[:, 0] - out[:, 1]) / (2.0 * h[:, :, None])).transpose(0, 2, 1)
    return J


def fd_grad_hess(f: Callable[[FloatArray], FloatArray], Z: FloatArray,
                 eps: float) -> tuple[FloatArray, FloatArray]:
    """Central-difference gradients and Hessians of a batched scalar function, in one call.

    Uses f(z), f(z +- h_i e_i) and f(z +- h_i e_i +- h_j e_j) (i < j): exact for quadratics up to
    rounding; 1 + 2 d^2 evaluations per point.

    Args:
        f: Maps (M, d) to (M,).
        Z: Points (N, d).
        eps: Relative step: h_i = eps (1 + |z_i|).

    Returns:
        Gradients (N, d) and symmetric Hessians (N, d, d).
    """
    N, d = Z.shape
    h = eps * (1.0 + np.abs(Z))
    E = np.eye(d)
    iu, ju = np.triu_indices(d, k=1)
    hi = h[:, :, None] * E  # (N, d, d): row i = h_i e_i
    parts = [Z[:, None, :], Z[:, None, :] + hi, Z[:, None, :] - hi]
    if len(iu):
        a, b = hi[:, iu], hi[:, ju]
        parts += [Z[:, None, :] + a + b, Z[:, None, :] + a - b, Z[:, None, :] - a + b, Z[:, None, :] - a - b]
    P = np.concatenate(parts, axis=1)
    v = f(P.reshape(-1, d)).reshape(N, -1)
    f0, fp, fm = v[:, 0], v[:, 1: 1 + d], v[:, 1 + d: 1 + 2 * d]
    g = (fp - fm) / (2.0 * h)
    H = np.zeros((N, d, d))
    H[:, np.arange(d), np.arange(d)] = (fp - 2.0 * f0[:, None] + fm) / (h * h)
    if len(iu):
        m = len(iu)
        o = 1 + 2 * d
        pp, pm, mp, mm = (v[:, o + q * m: o + (q + 1) * m] for q in range(4))
        off = (pp - pm - mp + mm) / (4.0 * h[:, iu] * h[:, ju])
        H[:, iu, ju] = off
        H[:, ju, iu] = off
    return g, H


def _rollout(model: _CountingModel, x0: FloatArray, U: FloatArray) -> FloatArray:
    X = np.empty((len(U) + 1, len(x0)))
    X[0] = x0
    for t in range(len(U)):
        X[t + 1] = model(X[t: t + 1], U[t: t + 1])[0]
    return X


def _backward(fx: FloatArray, fu: FloatArray, lx: FloatArray, lu: FloatArray, lxx: FloatArray,
              luu: FloatArray, lux: FloatArray, vx: FloatArray, vxx: FloatArray,
              mu: float) -> tuple[FloatArray, FloatArray, float, float] | None:
    """Riccati-like backward pass; None when a regularised Q_uu is not positive definite."""
    H, n, m = fu.shape
    k = np.zeros((H, m))
    K = np.zeros((H, m, n))
    dv1 = dv2 = 0.0
    Vx, Vxx = vx, vxx
    eye = np.eye(m)
    for t in range(H - 1, -1, -1):
        A, B = fx[t], fu[t]
        Qx = lx[t] + A.T @ Vx
        Qu = lu[t] + B.T @ Vx
        VB = Vxx @ B
        Qxx = lxx[t] + A.T @ Vxx @ A
        Quu = luu[t] + B.T @ VB
        Qux = lux[t] + VB.T @ A
        try:
            L = np.linalg.cholesky(Quu + mu * eye)
        except np.linalg.LinAlgError:
            return None
        sol = np.linalg.solve(L.T, np.linalg.solve(L, np.column_stack([Qu, Qux])))
        if not np.all(np.isfinite(sol)):
            return None
        k[t], K[t] = -sol[:, 0], -sol[:, 1:]
        dv1 += float(k[t] @ Qu)
        dv2 += float(0.5 * k[t] @ Quu @ k[t])
        Vx = Qx + K[t].T @ Quu @ k[t] + K[t].T @ Qu + Qux.T @ k[t]
        Vxx = Qxx + K[t].T @ Quu @ K[t] + K[t].T @ Qux + Qux.T @ K[t]
        Vxx = 0.5 * (Vxx + Vxx.T)
    return k, K, dv1, dv2


def ilqr(step: StepFn, x0: Any, U0: Any, stage_cost: StageCost, terminal_cost: TerminalCost,
         config: ILQRConfig | None = None,
         callback: Callable[[int, FloatArray, float], bool | None] | None = None) -> ILQRResult:
    """Iterative LQR with finite-difference derivatives (module docstring), run to convergence.

    Args:
        step: Batched model ``step(x (B, n), u (B, m)) -> x' (B, n)``; rows must be independent.
        x0: Start state (n,).
        U0: Initial actions (H, m).
        stage_cost: ``l(x (B, n), u (B, m)) -> (B,)``, summed over t = 0 .. H - 1.
        terminal_cost: ``l_f(x (B, n)) -> (B,)`` at x_H.
        config: Options (:class:`ILQRConfig`).
        callback: Called after each accepted iteration with (iteration, U, cost); returning
            False stops.

    Returns:
        The :class:`ILQRResult`.

    Raises:
        ValueError: For malformed shapes, non-finite inputs, or a model/cost returning wrong shapes.
    """
    cfg = config or ILQRConfig()
    x0a = np.asarray(x0, dtype=np.float64)
    U = np.array(U0, dtype=np.float64)
    if x0a.ndim != 1 or x0a.size == 0:
        raise ValueError(f"x0: expected a state of shape (n,), got {x0a.shape}")
    if U.ndim != 2 or U.shape[0] < 1 or U.shape[1] < 1:
        raise ValueError(f"U0: expected actions of shape (H, m), got {U.shape}")
    if not (np.isfinite(x0a).all() and np.isfinite(U).all()):
        raise ValueError("x0, U0: must be finite")
    H, m = U.shape
    n = len(x0a)
    model = _CountingModel(step, n)
    alphas = np.asarray(cfg.alphas, dtype=float)

    def total(Xs: FloatArray, Us: FloatArray) -> FloatArray:
        """Costs of A trajectories (A, H + 1, n), (A, H, m)."""
        A = len(Xs)
        lc = _values(stage_cost, Xs[:, :-1].reshape(A * H, n), Us.reshape(A * H, m), name="stage_cost")
        lf = _values(terminal_cost, Xs[:, -1], name="terminal_cost")
        out: FloatArray = lc.reshape(A, H).sum(axis=1) + lf
        return out

    X = _rollout(model, x0a, U)
    J = float(total(X[None], U[None])[0])
    costs = [J]
    mu, delta = float(cfg.mu_init), 1.0
    k = np.zeros((H, m))
    K = np.zeros((H, m, n))
    converged, message, it = False, "iteration cap reached", 0

    def raise_mu() -> bool:
        nonlocal mu, delta
        delta = max(cfg.mu_factor, delta * cfg.mu_factor)
        mu = max(cfg.mu_min, mu * delta)
        return mu <= cfg.mu_max

    for it in range(1, cfg.max_iter + 1):
        Z = np.concatenate([X[:-1], U], axis=1)
        J_f = fd_jacobian(lambda P: model(P[:, :n], P[:, n:]), Z, cfg.fd_eps)  # (H, n, n + m)
        fx, fu = J_f[:, :, :n], J_f[:, :, n:]
        g, Hs = fd_grad_hess(lambda P: _values(stage_cost, P[:, :n], P[:, n:], name="stage_cost"), Z,
                             cfg.cost_eps)
        lx, lu = g[:, :n], g[:, n:]
        lxx, luu, lux = Hs[:, :n, :n], Hs[:, n:, n:], Hs[:, n:, :n]
        gT, HT = fd_grad_hess(lambda P: _values(terminal_cost, P, name="terminal_cost"), X[-1:], cfg.cost_eps)
        accepted = False
        while True:
            bw = _backward(fx, fu, lx, lu, lxx, luu, lux, gT[0], HT[0], mu)
            if bw is None:
                if not raise_mu():
                    message = "regularisation limit reached (Q_uu not positive definite)"
                    break
                continue
            k, K, dv1, dv2 = bw
            expected_full = -(dv1 + dv2)
            if expected_full <= cfg.tol * max(abs(J), 1e-12) and mu <= cfg.mu_min:
                converged, message = True, "expected reduction below tolerance"
                break
            # Batched forward pass over all step lengths (line search).
            Aa = len(alphas)
            Xs = np.empty((Aa, H + 1, n))
            Us = np.empty((Aa, H, m))
            Xs[:, 0] = x0a
            valid = np.ones(Aa, dtype=bool)  # candidates whose actions stayed finite
            with np.errstate(all="ignore"):
                for t in range(H):
                    Us[:, t] = U[t] + alphas[:, None] * k[t] + (Xs[:, t] - X[t]) @ K[t].T
                    valid &= np.isfinite(Us[:, t]).all(axis=1)
                    Us[~valid, t] = 0.0  # never hand non-finite actions to the model
                    Xs[:, t + 1] = model(Xs[:, t], Us[:, t])
                    valid &= np.isfinite(Xs[:, t + 1]).all(axis=1)
                    Xs[~valid, t + 1] = x0a
            Js = np.where(valid, total(Xs, Us), np.inf)
            expected = -(alphas * dv1 + alphas * alphas * dv2)
            ratio = np.where(expected > 0, (J - Js) / np.where(expected > 0, expected, 1.0), -np.inf)
            good = np.flatnonzero(np.isfinite(Js) & (ratio > cfg.armijo) & (Js < J))
            if len(good):
                j = int(good[0])
                dJ = J - float(Js[j])
                X, U, J = Xs[j].copy(), Us[j].copy(), float(Js[j])
                costs.append(J)
                accepted = True
                delta = min(1.0 / cfg.mu_factor, delta / cfg.mu_factor)
                mu = mu * delta if mu * delta > cfg.mu_min else 0.0
                if dJ <= cfg.tol * max(abs(J + dJ), 1e-12):
                    converged, message = True, "relative cost change below tolerance"
                break
            if not raise_mu():
                message = "regularisation limit reached (line search failed)"
                break
        if converged or not accepted:
            break
        if callback is not None and callback(it, U.copy(), J) is False:
            message = "stopped by callback"
            break
    return ILQRResult(U, X, J, costs, K, k, it, converged, message, model.calls, model.rows, mu)


# -- navigation adapter ------------------------------------------------------------------------
@dataclass(frozen=True)
class NavILQRCost:
    """Smooth surrogate cost of a navigation episode for :func:`ilqr_plan`.

    ``l(x, u) = 0.5 action_reg ||u||^2`` per step and ``l_f(x) = 0.5 terminal_weight d(x)^2`` with
    d the distance to the goal box (MazeS3, FourRooms) or to the closest box (SelectObj: the
    reward's distance term; its +1 for the far box is a step without a gradient, so iLQR is led
    by the closest box as the reward's slope leads it).

    Attributes:
        goals: Box centres (G, 2).
        action_reg: Weight of the action regulariser (tiny: it only keeps u bounded).
        terminal_weight: Weight of the terminal term.
    """

    goals: FloatArray
    action_reg: float = 1e-4
    terminal_weight: float = 1.0

    def stage(self, x: FloatArray, u: FloatArray) -> FloatArray:
        """0.5 action_reg ||u||^2, (B,)."""
        out: FloatArray = 0.5 * self.action_reg * np.sum(u * u, axis=1)
        return out

    def terminal(self, x: FloatArray) -> FloatArray:
        """0.5 terminal_weight min_g ||x - g||^2, (B,)."""
        d2 = ((x[:, None, :] - self.goals[None]) ** 2).sum(axis=2)
        out: FloatArray = 0.5 * self.terminal_weight * d2.min(axis=1)
        return out


@dataclass
class _NavModel:
    layout: Any
    r2: float = field(init=False)
    goal: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        self.r2 = float(self.layout.success_radius) ** 2
        self.goal = np.asarray(self.layout.goals, dtype=np.float64)[0]

    def __call__(self, x: FloatArray, u: FloatArray) -> FloatArray:
        if np.isnan(u).any():
            raise ValueError("ilqr: NaN actions")
        nxt = nav_transition(self.layout, np.ascontiguousarray(x), np.ascontiguousarray(u))
        if self.layout.early_end:  # a reached goal ends the episode: the position stays
            d = x - self.goal
            done = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] < self.r2
            nxt[done] = x[done]
        return nxt


def ilqr_plan(task: str, seed: int, *, init: str = "zeros", init_sigma: float = 1.0,
              action_reg: float = 1e-4, terminal_weight: float = 1.0,
              config: ILQRConfig | None = None) -> tuple[FloatArray, dict[str, Any]]:
    """Plan a navigation episode open-loop with iLQR (appendix G), run to convergence.

    The model state is the agent position; its transition is the simulator's rule (walls and
    boxes reject the whole step, docs/tasks.md §1) with the goal absorbing for MazeS3 / FourRooms (the
    episode's early end), so the model's trajectory IS the simulator's for every plan. The cost is
    :class:`NavILQRCost`. Derivatives are finite differences through the real transition: where a
    step is rejected, the action has no effect and no gradient, which is why iLQR gets stuck in
    front of walls (the paper: "It cannot easily escape local optima"). The iLQR budget is not
    capped by rollouts (the paper: "run to convergence"); what it used is reported.

    Args:
        task: ``"MazeS3"``, ``"FourRooms"`` or ``"SelectObj"``.
        seed: Environment seed (trial i uses seed i); also seeds ``init="prior"``.
        init: Initial plan: ``"zeros"`` (no motion; tanh's slope is 1 there) or ``"prior"``
            (N(0, init_sigma^2) actions drawn with ``default_rng(seed)``).
        init_sigma: Standard deviation of the ``"prior"`` initial plan.
        action_reg: :attr:`NavILQRCost.action_reg`.
        terminal_weight: :attr:`NavILQRCost.terminal_weight`.
        config: :class:`ILQRConfig` (default: the defaults, max_iter 100).

    Returns:
        ``(plan, info)``: the actions (H, 2) and a dict with ``success``, ``return``, ``end_t``
        (the plan executed by :class:`~lap3.envs.nav.sim.NavSim`), ``cost``, ``costs``,
        ``iterations``, ``converged``, ``message``, ``model_steps`` (simulated transitions),
        ``model_calls``, ``rollouts`` (model_steps / H, in episode-length rollouts),
        ``states`` (the model's positions, (H + 1, 2)) and ``wall_time`` (s).

    Raises:
        ValueError: For an unknown task or init, or a bad init_sigma.
    """
    if task not in ALL_NAV_TASKS:
        raise ValueError(f"task: unknown navigation task {task!r}; choose from {', '.join(ALL_NAV_TASKS)}")
    if init not in ("zeros", "prior"):
        raise ValueError(f"init: expected 'zeros' or 'prior', got {init!r}")
    if not (isinstance(init_sigma, int | float) and np.isfinite(init_sigma) and init_sigma > 0):
        raise ValueError(f"init_sigma: expected a finite number > 0, got {init_sigma!r}")
    from lap3.envs.nav.layouts import make_layout
    from lap3.envs.nav.sim import NavSim

    t0 = time.perf_counter()
    layout = make_layout(task, seed)
    sim = NavSim(layout)
    H = int(layout.horizon)
    U0 = (np.zeros((H, 2)) if init == "zeros"
          else init_sigma * np.random.default_rng(seed).standard_normal((H, 2)))
    cost = NavILQRCost(np.asarray(layout.goals, dtype=np.float64), action_reg, terminal_weight)
    res = ilqr(_NavModel(layout), np.asarray(layout.start, dtype=np.float64), U0, cost.stage, cost.terminal,
               config)
    ro = sim.rollout(sim.initial_state(), res.U[None], record_every=H)
    info: dict[str, Any] = {
        "success": float(bool(ro.success[0])), "return": float(ro.returns[0]), "end_t": float(ro.end_t[0]),
        "cost": res.cost, "costs": res.costs, "iterations": res.n_iter, "converged": res.converged,
        "message": res.message, "model_steps": res.model_steps, "model_calls": res.model_calls,
        "rollouts": res.model_steps / H, "states": res.X, "wall_time": time.perf_counter() - t0}
    return res.U, info
