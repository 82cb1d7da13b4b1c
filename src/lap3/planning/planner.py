"""A trajectory-optimising planner that speaks rewards (maximises returns).

The planner optimises a whole action sequence, flattened to x in R^(H*A), with any registered
optimiser, in an unbounded space with the Gaussian prior N(x0, sigma0^2 I) (appendix G,
docs/algorithm.md §2: sigma_init = 8 for the navigation tasks). Candidate sequences are scored by a batched
rollout function ``evaluate(state, action_seqs[B, H, A]) -> returns[B]`` (or ``-> (returns,
features)``, the features feeding latent partitions). Model: mbrl-lib's
``TrajectoryOptimizerAgent`` and pytorch_mppi's ``MPPI``.

Open loop (``replan_every=None``, the paper's MiniWorld protocol): :meth:`Planner.act` plans
once from the first state it sees and then returns the plan's actions in order. With
``replan_every=k`` (MPC, appendix C uses k = 5) it replans every k steps from the current state,
warm-started from the previous plan shifted by k and padded with zeros: the shifted plan is the
prior's centre x0 (so CEM and CMA-ES start their mean there, LaP3 and RS draw their initial
samples around it) and, with ``warm_start_eval=True``, it is also evaluated first (one evaluation
of the budget), so a replan never returns a worse plan than the one it replaces.

``action_corr=rho > 0`` makes the optimiser search time-correlated coordinates instead of the
actions themselves (:class:`lap3.planning.action_noise.AR1Actions`): every candidate the optimiser
proposes is decoded to actions before ``evaluate`` sees it, plans and warm starts are given in
actions, so nothing outside the planner changes. ``rho = 0`` (default) is the paper's setting.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from concurrent.futures import Executor
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import OptimizeResult

from lap3._checks import check_positive
from lap3.base import Optimizer, make_config
from lap3.minimize import Callback, ObjectiveError, _result, _split_output, maximize
from lap3.planning.action_noise import AR1Actions
from lap3.registry import get_optimizer_class, make_optimizer, with_budget_hint
from lap3.space import FloatArray, Space

Evaluate = Callable[[Any, FloatArray], Any]
"""``evaluate(state, action_seqs (B, H, A)) -> returns (B,)`` or ``(returns, features (B, ...))``."""


def _pos_int(name: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
        raise ValueError(f"{name}: expected a positive integer, got {v!r}")
    return int(v)


class _Rollouts:
    """The objective of one plan: candidates x -> ``evaluate(state, actions)``. A class, not a
    closure, so that it pickles for process and cluster executors whenever ``evaluate`` and
    ``state`` do."""

    def __init__(self, evaluate: Evaluate, state: Any, basis: AR1Actions, horizon: int,
                 action_dim: int) -> None:
        self.evaluate = evaluate
        self.state = state
        self.basis = basis
        self.shape = (horizon, action_dim)

    def __call__(self, X: FloatArray) -> Any:
        seqs = self.basis.to_actions(np.asarray(X, dtype=float).reshape(-1, *self.shape))
        return self.evaluate(self.state, seqs)


class Planner:
    """Plan action sequences by maximising returns with a registered optimiser.

    Args:
        method: Registered optimiser name (see :func:`lap3.available_methods`).
        horizon: H, the number of steps of a plan.
        action_dim: A, the size of one action.
        evaluate: The batched rollout function (see :data:`Evaluate`), called with the state
            given to :meth:`plan` and candidates of shape (B, H, A).
        replan_every: None for open-loop execution (replan only when a plan is used up), or k
            to replan every k actions (1 <= k <= H).
        budget: Evaluations (rollouts) per plan.
        sigma0: Standard deviation of the Gaussian prior over each action coordinate.
        seed: Seed of the planner; plan number j uses an optimiser seeded by the child
            ``SeedSequence(seed, spawn_key=(j,))``, so runs are reproducible per seed.
        batch_size: Candidates per optimiser ask (default: the optimiser's preference).
        warm_start_eval: Evaluate the shifted previous plan first when replanning.
        action_corr: Correlation rho in [0, 1) of consecutive actions in the optimiser's
            coordinates (see the module docstring; 0: search the actions directly).
        progress: Show a progress bar during each plan.
        callback: Passed to :func:`lap3.maximize` (return False to stop a plan early).
        executor: A ``concurrent.futures.Executor`` (threads, processes, Dask's
            ``client.get_executor()``) that runs the rollouts of each batch in parallel; a plan
            is the same as without it for the same seed and batch size. ``evaluate`` and the
            state must pickle for process or cluster executors.
        asynchronous: With ``executor``: keep ``batch_size`` rollouts in flight (see
            :func:`lap3.minimize`).
        chunk_size: With ``executor``: candidate sequences per task (default 1), so that a
            batched simulator rolls out blocks on each worker.
        **method_options: Options of the optimiser (e.g. ``cp=2.0`` for LaP3), validated here.
            An optimiser with a ``horizon`` option (iCEM's time-correlated noise) gets the plan's
            horizon unless it is given; LaP3's ``sampler="categorical"`` gets ``categories=
            action_dim`` (each step's row of logits, decoded by argmax).

    Attributes:
        last_result: The :class:`scipy.optimize.OptimizeResult` of the latest plan (returns in
            the caller's sign), or None before the first plan.
        n_plans: Plans made since the last :meth:`reset`.
        t: Actions returned by :meth:`act` since the last :meth:`reset`.

    Raises:
        ValueError: on bad sizes, budget, sigma0, replan interval, method or options.
    """

    def __init__(self, method: str = "lap3", *, horizon: int, action_dim: int,
                 evaluate: Evaluate, replan_every: int | None = None, budget: int = 2000,
                 sigma0: float = 8.0, seed: int = 0, batch_size: int | None = None,
                 warm_start_eval: bool = True, action_corr: float = 0.0, progress: bool = False,
                 callback: Callback | None = None, executor: Executor | None = None,
                 asynchronous: bool = False, chunk_size: int | None = None,
                 **method_options: Any) -> None:
        self.horizon = _pos_int("horizon", horizon)
        self.action_dim = _pos_int("action_dim", action_dim)
        self.budget = _pos_int("budget", budget)
        if not callable(evaluate):
            raise TypeError(f"evaluate: expected a callable, got {type(evaluate).__name__}")
        if replan_every is not None:
            replan_every = _pos_int("replan_every", replan_every)
            if replan_every > self.horizon:
                raise ValueError(f"replan_every: expected at most the horizon {self.horizon}, "
                                 f"got {replan_every}")
        s = check_positive("sigma0", sigma0)
        if batch_size is not None:
            batch_size = _pos_int("batch_size", batch_size)
        if chunk_size is not None:
            chunk_size = _pos_int("chunk_size", chunk_size)
        if asynchronous and executor is None:
            raise ValueError("asynchronous: needs an executor")
        if not isinstance(method, str):
            raise TypeError(f"method: expected a registered optimiser name, got {method!r}")
        klass = get_optimizer_class(method)
        if "horizon" in {f.name for f in dataclasses.fields(klass.Config)}:
            # Methods whose noise runs along time (iCEM) read the plan as (H, A) steps.
            method_options.setdefault("horizon", self.horizon)
        if method_options.get("sampler") == "categorical":
            # The categorical sampler breeds argmax rows: a plan's rows are its steps' choices.
            method_options.setdefault("categories", self.action_dim)
            if action_corr:
                raise ValueError("action_corr: the categorical sampler changes rows of the plan "
                                 "itself; it needs action_corr=0")
        make_config(klass, method_options)  # fail early on bad options
        self.basis = AR1Actions(self.horizon, self.action_dim, action_corr)
        self.method = method
        self.evaluate = evaluate
        self.replan_every = replan_every
        self.sigma0 = s
        self.batch_size = batch_size
        self.warm_start_eval = bool(warm_start_eval)
        self.progress = bool(progress)
        self.callback = callback
        self.executor = executor
        self.asynchronous = bool(asynchronous)
        self.chunk_size = chunk_size
        self.method_options = dict(method_options)
        self.reset(seed)

    @classmethod
    def from_preset(cls, name: str, method: str = "lap3", *, horizon: int, action_dim: int,
                    evaluate: Evaluate, family: str = "nav", task: str | None = None,
                    budget: int = 2000, **options: Any) -> Planner:
        """A planner with preset ``name``'s settings for ``method`` on a task of ``family``
        (:func:`lap3.optimizers.presets.preset`, docs/algorithm.md §10) at ``budget`` rollouts:
        ``Planner(method, ...)`` alone gets the optimiser's black-box defaults, while e.g. the
        recommended navigation preset adds AR(1) coordinates, the novelty bonus and
        continuations of the leaf's best plan. ``task`` names the task where a preset differs
        per task (FourRooms' correlation, SelectObj's Cp). ``options`` override the preset's.

        The preset's options of the task itself (``preset(...).task``: the strict success rule,
        which latent to render) are the task's (``make_task(name, seed, **those)``). A preset
        that partitions on the rollouts' features (``latent="features"``) needs an ``evaluate``
        that returns them.

        Raises:
            ValueError: for an unknown preset, family or method, or a bad option.
        """
        from lap3.optimizers.presets import preset  # imports every optimiser

        p = preset(name, get_optimizer_class(method).name, family, task, budget)
        return cls(method, horizon=horizon, action_dim=action_dim, evaluate=evaluate,
                   budget=budget, **{**p.method, **p.planner, **options})

    @property
    def dim(self) -> int:
        """Size H * A of the optimised vector."""
        return self.horizon * self.action_dim

    def reset(self, seed: int | None = None) -> None:
        """Forget the current plan and counters; optionally set a new seed."""
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
                raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
            self.seed = int(seed)
        self.n_plans = 0
        self.t = 0
        self.last_result: OptimizeResult | None = None
        self._plan: FloatArray | None = None
        self._pos = 0

    @property
    def current_plan(self) -> FloatArray | None:
        """The plan :meth:`act` is executing, shape (H, A), or None."""
        return None if self._plan is None else self._plan.copy()

    def _plan_seed(self) -> int:
        ss = np.random.SeedSequence(self.seed, spawn_key=(self.n_plans,))
        return int(ss.generate_state(1, dtype=np.uint32)[0])

    def new_optimizer(self, warm_start: ArrayLike | None = None) -> Optimizer:
        """The optimiser of the next plan (prior centred on ``warm_start``, default zeros)."""
        x0 = (np.zeros(self.dim) if warm_start is None
              else self.basis.to_coords(self._check_seq(warm_start)[None])[0])
        space = Space.gaussian(x0, self.sigma0)
        opts = with_budget_hint(self.method, self.method_options, self.budget)
        return make_optimizer(self.method, space, seed=self._plan_seed(), **opts)

    def _check_seq(self, seq: ArrayLike) -> FloatArray:
        a = np.asarray(seq, dtype=float)
        if a.size != self.dim or a.ndim not in (1, 2):
            raise ValueError(f"warm_start: expected shape ({self.horizon}, {self.action_dim}) "
                             f"or ({self.dim},), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("warm_start: contains NaN or inf")
        return a.reshape(self.horizon, self.action_dim)

    def plan(self, state: Any, warm_start: ArrayLike | None = None) -> FloatArray:
        """Optimise an action sequence from ``state``.

        Args:
            state: Passed unchanged to ``evaluate``.
            warm_start: An initial guess, shape (H, A): the prior's centre, and evaluated
                first when ``warm_start_eval`` is set.

        Returns:
            The best action sequence found, shape (H, A); :attr:`last_result` has the rest.
        """
        opt = self.new_optimizer(warm_start)
        fun = _Rollouts(self.evaluate, state, self.basis, self.horizon, self.action_dim)

        if warm_start is not None and self.warm_start_eval:
            x0 = opt.space.x0[None, :].copy()
            try:
                returns, feats = _split_output(fun(x0), 1)
                opt.check_tell(x0, returns, feats)
            except Exception as exc:
                res = _result(opt, 0, time.perf_counter(), f"objective failed: {exc}", False,
                              -1.0, True)
                raise ObjectiveError(f"evaluate failed on the warm start: {exc}", res) from exc
            # The planning edge (see lap3.base): optimisers minimise, so tell -return. The
            # loop below does the same inside lap3.maximize.
            opt.tell(x0, -returns, feats)
        res = maximize(fun, None, self.budget, method=opt, vectorized=True,
                       batch_size=self.batch_size, progress=self.progress,
                       callback=self.callback, executor=self.executor,
                       asynchronous=self.asynchronous, chunk_size=self.chunk_size)
        self.n_plans += 1
        self.last_result = res
        return self.basis.to_actions(np.asarray(res.x, dtype=float)[None])[0]

    def shifted(self, k: int) -> FloatArray | None:
        """The current plan advanced by ``k`` steps and padded with zeros (None if none)."""
        if self._plan is None or k >= self.horizon:
            return None
        out = np.zeros_like(self._plan)
        out[: self.horizon - k] = self._plan[k:]
        return out

    def act(self, state: Any) -> FloatArray:
        """The next action, shape (A,), planning from ``state`` when needed.

        A plan is made at the first call, every ``replan_every`` calls (warm-started from the
        shifted plan), and whenever the current plan is used up.
        """
        due = (self._plan is None or self._pos >= self.horizon
               or (self.replan_every is not None and self._pos >= self.replan_every))
        if due:
            warm = self.shifted(self._pos) if self.replan_every is not None else None
            self._plan = self.plan(state, warm_start=warm)
            self._pos = 0
        assert self._plan is not None
        a = self._plan[self._pos].copy()
        self._pos += 1
        self.t += 1
        return a

    def __repr__(self) -> str:
        return (f"Planner(method={self.method!r}, horizon={self.horizon}, "
                f"action_dim={self.action_dim}, budget={self.budget}, "
                f"replan_every={self.replan_every}, sigma0={self.sigma0}, seed={self.seed})")
