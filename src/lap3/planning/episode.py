"""One function runs a task with a method: :func:`run_episode`, used by the CLI (``lap3 plan``,
``lap3 run``), the experiment runner and every benchmark script.

For a planning task (:class:`lap3.tasks.base.PlanningTask`) it plans the episode open-loop
from its initial state with a :class:`~lap3.planning.planner.Planner` (the paper's MiniWorld
and MiniGrid protocol, appendix H), executes the best plan and reports its outcome; a
closed-loop task (:class:`lap3.planning.mpc.ClosedLoopTask`, the control tasks of appendix C)
is run by model-predictive control instead, the budget counting rollouts per replanning step;
for an objective task it minimises the objective (appendix D). The method's options come from a
named preset (:mod:`lap3.optimizers.presets`) and the caller's overrides.
"""

from __future__ import annotations

import time
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import OptimizeResult

from lap3.base import Optimizer
from lap3.minimize import Callback, minimize
from lap3.planning.mpc import ClosedLoopTask, LearningTask, run_learning, run_mpc
from lap3.planning.planner import Planner
from lap3.registry import get_optimizer_class
from lap3.space import FloatArray
from lap3.tasks.base import PlanningTask
from lap3.tasks.registry import make_task, task_family_name

PLANNER_OPTIONS = ("action_corr", "batch_size")
"""Options that go to the :class:`~lap3.planning.planner.Planner`, not the optimiser
(``batch_size`` among options: candidates per ask, as the ``batch_size`` argument)."""
TASK_LATENT = "task"
"""``latent="task"`` (or ``"features"``) is replaced by the task's own ``partition_latent``
(e.g. ``"nav-cnn-authors:MazeS3:7"``, which depends on the episode's seed; ``"x"`` for a task
that returns no features)."""
PLAN_BATCH = 20
"""Default candidates per ask in planning episodes: rollouts are simulated 20 at a time (the
budget and the search are unchanged in kind; the authors evaluated one candidate per iteration)."""
PLAN_BUDGET = 2000
"""Default rollouts per planning episode (the paper's MiniWorld and MiniGrid budget)."""
OBJECTIVE_BUDGET = 1000
"""Default evaluations for an objective task (the paper's 20-D synthetic budget)."""


@dataclass
class Episode:
    """What :func:`run_episode` did.

    Attributes:
        task: Task name (or the task's class name when given an object).
        method: Registered method name.
        preset: The preset used (None: the options alone).
        seed: Environment seed of a planning task, and the optimiser's seed.
        planning: Whether the task was planned (returns maximised) or minimised.
        options: The optimiser options used (preset, then overrides, latent resolved).
        planner_options: The planner's options (planning tasks).
        task_options: The task's options (when built by name).
        x: The best point (objective) or the executed plan, shape (H, A) (planning).
        value: The best value (objective, minimised) or the best return found (planning).
        regret: ``value - optimum`` when the objective's optimum is known.
        metrics: The executed plan's outcome (``success``, ``return``, ...; planning only).
        trace: Best-so-far value after each evaluation, in the task's sense.
        nfev: Evaluations spent.
        wall_s: Wall time of the search.
        result: The :class:`scipy.optimize.OptimizeResult` of the search.
        optimizer: The finished optimiser (its samples, partition, latent map).
        task_object: The task itself.
        note: The preset's note for the user (see :class:`~lap3.optimizers.presets.Preset`).
    """

    task: str
    method: str
    preset: str | None
    seed: int
    planning: bool
    options: dict[str, Any]
    planner_options: dict[str, Any]
    task_options: dict[str, Any]
    x: FloatArray
    value: float
    regret: float | None
    metrics: dict[str, float]
    trace: FloatArray
    nfev: int
    wall_s: float
    result: OptimizeResult = field(repr=False)
    optimizer: Optimizer | None = field(repr=False)
    task_object: Any = field(repr=False)
    note: str = ""


def _family_of(task: Any) -> str:
    fam = getattr(type(task), "family", None)
    return fam if isinstance(fam, str) else "synthetic"


def resolve_latent(options: dict[str, Any], task: Any) -> dict[str, Any]:
    """``options`` with ``latent="task"``/``"features"`` replaced by the task's own latent."""
    if options.get("latent") in (TASK_LATENT, "features") and hasattr(task, "partition_latent"):
        return {**options, "latent": str(task.partition_latent)}
    return options


def run_episode(task: str | Any, method: str = "lap3", *, preset: str | None = "paper",
                budget: int | None = None, seed: int = 0, options: dict[str, Any] | None = None,
                task_options: dict[str, Any] | None = None, batch_size: int | None = None,
                executor: Executor | None = None, asynchronous: bool = False,
                chunk_size: int | None = None, progress: bool = False,
                callback: Callback | None = None) -> Episode:
    """Run ``method`` on ``task`` once: plan the episode (planning tasks) or minimise it.

    Args:
        task: A task name (``lap3 list``) built with :func:`lap3.tasks.make_task` for
            environment ``seed``, or a task object.
        method: A registered method name.
        preset: ``"paper"``, ``"recommended"`` or None (``options`` alone).
        budget: Evaluations (default: the task's ``default_budget``, else :data:`PLAN_BUDGET`
            for planning, :data:`OBJECTIVE_BUDGET` for an objective).
        seed: Environment seed of a planning task by name, and the optimiser's (planner's) seed.
        options: Method (and planner) options overriding the preset's.
        task_options: Task options overriding the preset's (task by name only).
        batch_size: Candidates per ask (planning: default the preset's, else the task's
            ``default_batch``, else :data:`PLAN_BATCH`).
        executor, asynchronous, chunk_size, progress, callback: As :func:`lap3.minimize`.

    Raises:
        ValueError: for an unknown task, method, preset or option.
        lap3.ObjectiveError: when the objective fails (with the partial result).
    """
    from lap3.optimizers.presets import preset as named_preset  # imports the optimisers

    klass = get_optimizer_class(method)
    name = task if isinstance(task, str) else type(task).__name__
    family = task_family_name(task) if isinstance(task, str) else _family_of(task)
    p = named_preset(preset, klass.name, family, name, budget or None) if preset is not None else None
    opts = {**(p.method if p else {}), **(options or {})}
    planner_opts = {**(p.planner if p else {}), **{k: opts.pop(k) for k in PLANNER_OPTIONS if k in opts}}
    t_opts: dict[str, Any] = {}
    if isinstance(task, str):
        t_opts = {**(p.task if p else {}), **(task_options or {})}
        task = make_task(task, seed=seed, **t_opts)
    elif task_options:
        raise ValueError("task_options: only for a task given by name")
    opts = resolve_latent(opts, task)
    t0 = time.perf_counter()
    if isinstance(task, PlanningTask):
        h = opts.pop("horizon", task.horizon)  # the plan's own (the Planner passes it on)
        if h != task.horizon:
            raise ValueError(f"options: horizon {h!r} differs from the task's plan horizon {task.horizon}")
        # Candidates per ask: the caller's, else the preset's (the paper's LaP3 asks one per
        # selection, as the authors), else PLAN_BATCH.
        preset_batch = planner_opts.pop("batch_size", None)
        bs = batch_size or preset_batch or int(getattr(task, "default_batch", PLAN_BATCH))
        closed_loop = isinstance(task, ClosedLoopTask)
        planner = Planner(klass.name, horizon=int(task.horizon), action_dim=int(task.action_dim),
                          evaluate=task.evaluate,
                          budget=budget or int(getattr(task, "default_budget", PLAN_BUDGET)),
                          sigma0=float(task.space.sigma0), seed=seed,
                          batch_size=bs, progress=progress and not closed_loop,
                          replan_every=getattr(task, "replan_every", None) if closed_loop else None,
                          callback=callback, executor=executor, asynchronous=asynchronous,
                          chunk_size=chunk_size, **planner_opts, **opts)
        planner_opts["batch_size"] = bs
        if closed_loop:
            return _closed_loop_episode(task, planner, name, klass.name, preset, seed, opts,
                                        planner_opts, t_opts, progress, p.note if p else "")
        plan = planner.plan(task.initial_state())
        res = planner.last_result
        assert res is not None
        metrics = {k: float(v) for k, v in task.outcome(plan).items()}
        return Episode(name, klass.name, preset, seed, True, opts, planner_opts, t_opts, plan,
                       float(res.fun), None, metrics, res.history.best_so_far, int(res.nfev),
                       time.perf_counter() - t0, res, res.optimizer, task, p.note if p else "")
    if planner_opts:
        raise ValueError(f"options: {', '.join(planner_opts)} only apply to planning tasks")
    res = minimize(task, task.space, budget or OBJECTIVE_BUDGET, method=klass.name, seed=seed,
                   vectorized=bool(getattr(task, "vectorized", True)), batch_size=batch_size,
                   executor=executor, asynchronous=asynchronous, chunk_size=chunk_size,
                   progress=progress, callback=callback, **opts)
    optimum = getattr(task, "optimum", None)
    regret = None if optimum is None else float(res.fun) - float(optimum)
    trace = np.asarray(res.history.best_so_far, dtype=float)
    return Episode(name, klass.name, preset, seed, False, opts, {}, t_opts,
                   np.asarray(res.x, dtype=float), float(res.fun), regret, {}, trace,
                   int(res.nfev), time.perf_counter() - t0, res, res.optimizer, task,
                   p.note if p else "")


def _closed_loop_episode(task: Any, planner: Planner, name: str, method: str, preset: str | None,
                         seed: int, opts: dict[str, Any], planner_opts: dict[str, Any],
                         t_opts: dict[str, Any], progress: bool, note: str) -> Episode:
    """:func:`run_episode` for a :class:`~lap3.planning.mpc.ClosedLoopTask`: one MPC episode.

    ``x`` is the executed actions (T, A), ``value`` and ``metrics["return"]`` the episode's
    return, ``trace`` the cumulative reward after each executed step, ``nfev`` the rollouts of
    all replanning steps. A :class:`~lap3.planning.mpc.LearningTask` runs all its episodes:
    ``x``, ``value`` and ``return`` are the last episode's, ``trace`` every episode's return.
    """
    if isinstance(task, LearningTask):
        t0 = time.perf_counter()
        runs = run_learning(task, planner, progress=progress)
        rets = np.array([r.episode_return for r in runs])
        run = runs[-1]
        metrics = {**run.metrics(), "first_return": float(rets[0]), "mean_return": float(rets.mean()),
                   "rollouts": float(sum(r.nfev for r in runs))}
        summarize = getattr(task, "summarize", None)
        if callable(summarize):  # e.g. PETS on navigation: the fraction of seeds solved
            metrics.update({k: float(v) for k, v in summarize(runs).items()})
        trace, nfev = rets, sum(r.nfev for r in runs)
        wall, n_plans = time.perf_counter() - t0, sum(r.n_plans for r in runs)  # fits included
    else:
        run = run_mpc(task, planner, progress=progress)
        metrics, trace, nfev = run.metrics(), np.cumsum(run.rewards), run.nfev
        wall, n_plans = run.wall_s, run.n_plans
    planner_opts = {**planner_opts, "replan_every": task.replan_every}
    res = OptimizeResult(x=run.actions, fun=run.episode_return, nfev=nfev, nit=n_plans,
                         success=True, message="episode finished", history=None,
                         optimizer=None, wall_time=wall)
    return Episode(name, method, preset, seed, True, opts, planner_opts, t_opts, run.actions,
                   run.episode_return, None, metrics, trace, nfev, wall, res, None, task, note)
