"""Run an experiment: every (setting, seed) trial not yet stored, in a local process pool.

Trials run in worker processes (``spawn`` context, one BLAS/OpenMP thread each, since the
parallelism is across trials); results come back to the main process, which alone writes the
:class:`~lap3.runner.store.ResultStore`, committing each trial as it arrives. A failing trial is
recorded and reported at the end; it never loses the others.

A task that is a :class:`PlanningTask` (e.g. a navigation episode) is run as a planning trial:
a :class:`~lap3.planning.planner.Planner` maximises the return from the episode's initial state, the best
plan is executed open-loop, and its outcome (``success``, ``return``) is stored with the trial.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import multiprocessing
import os
import traceback
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from lap3.base import Optimizer
from lap3.minimize import minimize
from lap3.planning.planner import Planner
from lap3.registry import get_optimizer_class, make_optimizer
from lap3.runner.experiments import Experiment, Setting, make_objective, task_family
from lap3.runner.store import ResultStore
from lap3.space import FloatArray

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@dataclass(frozen=True)
class Job:
    """One trial to run: a setting and its seed (the trial number)."""

    setting: Setting
    seed: int


@dataclass(frozen=True)
class TrialOutcome:
    """A finished trial (see :class:`~lap3.runner.store.TrialRecord` for the fields)."""

    job: Job
    value: float
    regret: float | None
    nfev: int
    trace: FloatArray
    wall_s: float
    metrics: dict[str, float] = field(default_factory=dict)


@runtime_checkable
class PlanningTask(Protocol):
    """What a planning trial needs from a task (see :class:`lap3.tasks.nav.NavObjective`)."""

    horizon: int
    action_dim: int

    @property
    def space(self) -> Any:
        """The search space (its ``sigma0`` is the planner's prior)."""

    def initial_state(self) -> Any:
        """The episode's start state."""

    def evaluate(self, state: Any, action_seqs: Any) -> Any:
        """Batched rollouts: returns (B,), or (returns, features)."""

    def outcome(self, plan: Any) -> dict[str, float]:
        """Execute a plan (H, A): at least ``success`` (0/1) and ``return``."""


@dataclass(frozen=True)
class Failure:
    """A trial that raised: ``error`` is one line, ``detail`` the worker's traceback."""

    job: Job
    error: str
    detail: str = ""

    def describe(self) -> str:
        """One line naming the cell, the seed and the error."""
        s = self.job.setting
        return f"{s.row} on {s.column}, seed {self.job.seed}: {self.error}"


@dataclass
class RunSummary:
    """What :func:`run_experiment` did."""

    experiment: str
    total: int
    skipped: int
    completed: int = 0
    failures: list[Failure] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """Whether every trial is now stored."""
        return not self.failures


# -- one trial -------------------------------------------------------------------------------

TASK_LATENT = "task"
"""An option ``latent="task"`` in a planning setting is replaced by the task's own
``partition_latent`` (e.g. ``"nav-cnn-authors:MazeS3:7"``, which depends on the trial's seed)."""

PLANNER_OPTIONS = ("action_corr",)
"""Options of a planning setting that go to the :class:`~lap3.planning.planner.Planner`, not the optimiser."""


def method_options(options: dict[str, Any]) -> dict[str, Any]:
    """``options`` without the planner's own (:data:`PLANNER_OPTIONS`)."""
    return {k: v for k, v in options.items() if k not in PLANNER_OPTIONS}


PLAN_BATCH = 20
"""Candidates per ask in planning trials: rollouts are simulated 20 at a time (the budget and
the search are unchanged in kind; the authors' loop evaluated one candidate per iteration)."""

def run_trial(job: Job) -> TrialOutcome:
    """Run one trial in this process: ``minimize(task, task.space, budget, method, seed)``, or
    for a :class:`PlanningTask` (built for environment seed ``job.seed``), a planning trial."""
    return run_trial_with_optimizer(job)[0]


def run_trial_with_optimizer(job: Job) -> tuple[TrialOutcome, Optimizer | None]:
    """:func:`run_trial`, also returning the finished optimiser (what the table cannot hold:
    its samples, partition tree and latent map; see :mod:`lap3.runner.rerun`).

    Returns:
        The outcome, identical to :func:`run_trial`'s, and the optimiser after its last tell
        (for a planning trial, the optimiser of the planner's one plan).
    """
    s = job.setting
    task = make_objective(s.task, seed=job.seed, **dict(s.task_kwargs))
    if isinstance(task, PlanningTask):
        return _planning_trial(job, task)
    res = minimize(task, task.space, s.budget, method=s.method, seed=job.seed,
                   vectorized=bool(getattr(task, "vectorized", True)), **dict(s.options))
    best = res.history.best_so_far
    optimum = getattr(task, "optimum", None)
    if optimum is None:
        out = TrialOutcome(job, float(res.fun), None, int(res.nfev), best, float(res.wall_time))
    else:
        out = TrialOutcome(job, float(res.fun), float(res.fun) - float(optimum), int(res.nfev),
                           best - float(optimum), float(res.wall_time))
    return out, res.optimizer


def run_planning_trial(job: Job, task: PlanningTask) -> TrialOutcome:
    """Plan once from the task's initial state with ``budget`` rollouts (optimiser seed =
    trial seed), execute the best plan open-loop and record its outcome.

    ``value`` and ``trace`` are the best return found and the best-so-far return after each
    rollout; ``metrics`` holds the task's outcome (``success``, ``return``, ...).
    """
    return _planning_trial(job, task)[0]


def _planning_trial(job: Job, task: PlanningTask) -> tuple[TrialOutcome, Optimizer | None]:
    """:func:`run_planning_trial` and the optimiser of the plan."""
    s = job.setting
    options = dict(s.options)
    if options.get("latent") == TASK_LATENT:
        options["latent"] = str(task.partition_latent)  # type: ignore[attr-defined]
    planner_kw = {k: options.pop(k) for k in PLANNER_OPTIONS if k in options}
    planner = Planner(s.method, horizon=int(task.horizon), action_dim=int(task.action_dim),
                      evaluate=task.evaluate, budget=s.budget, sigma0=float(task.space.sigma0),
                      seed=job.seed, batch_size=PLAN_BATCH, **planner_kw, **options)
    plan = planner.plan(task.initial_state())
    res = planner.last_result
    assert res is not None
    metrics = {k: float(v) for k, v in task.outcome(plan).items()}
    out = TrialOutcome(job, float(res.fun), None, int(res.nfev), res.history.best_so_far,
                       float(res.wall_time), metrics)
    return out, res.optimizer


def _safe_trial(job: Job) -> TrialOutcome | Failure:
    try:
        return run_trial(job)
    except Exception as exc:  # reported, never lost: one bad trial must not stop the others
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        return Failure(job, f"{type(exc).__name__}: {msg}", traceback.format_exc())


# -- threads and workers ---------------------------------------------------------------------
@contextlib.contextmanager
def single_threaded_env() -> Iterator[None]:
    """Set ``OMP/OPENBLAS/MKL_NUM_THREADS=1`` in ``os.environ`` (inherited by the workers,
    which load BLAS before any initializer runs); restore the old values afterwards."""
    old = {v: os.environ.get(v) for v in THREAD_VARS}
    os.environ.update({v: "1" for v in THREAD_VARS})
    try:
        yield
    finally:
        for v, val in old.items():
            if val is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = val


def _limit_loaded_threadpools() -> Any:
    """Limit BLAS/OpenMP pools already loaded in this process to one thread."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - scikit-learn depends on threadpoolctl
        return contextlib.nullcontext()
    return threadpool_limits(limits=1)


def _init_worker(preload: tuple[str, ...]) -> None:
    """Pool initializer: one thread per worker, and import the modules that register the
    experiment's tasks and methods (a spawned worker starts with empty registries)."""
    os.environ.update({v: "1" for v in THREAD_VARS})
    _limit_loaded_threadpools()
    for mod in preload:
        with contextlib.suppress(ImportError):
            importlib.import_module(mod)


def _preload_modules(settings: list[Setting]) -> tuple[str, ...]:
    mods: set[str] = set()
    for s in settings:
        mods.add(task_family(s.task).make.__module__)
        mods.add(get_optimizer_class(s.method).__module__)
    return tuple(sorted(m for m in mods if m not in ("__main__", "__mp_main__")))


# -- the run ---------------------------------------------------------------------------------
def validate(experiment: Experiment) -> None:
    """Check that every method and task exists and that options are accepted, before running.

    Raises:
        ValueError: one message naming what is wrong.
    """
    from lap3.registry import available_methods

    missing = []
    for method in sorted({s.method for s in experiment.settings}):
        try:
            get_optimizer_class(method)
        except ValueError:
            missing.append(method)
    if missing:
        raise ValueError(
            f"experiment {experiment.name!r}: method(s) {', '.join(missing)} not registered "
            f"(available: {', '.join(available_methods())}); run a subset of methods")
    for s in experiment.settings:
        try:
            task = make_objective(s.task, seed=0, **dict(s.task_kwargs))
            opts = method_options(dict(s.options))
            if opts.get("latent") == TASK_LATENT:
                opts["latent"] = "auto"  # resolved per trial
            make_optimizer(s.method, task.space, seed=0, **opts)
        except ValueError as exc:
            raise ValueError(f"{s.row} on {s.column}: {exc}") from exc


def pending_jobs(experiment: Experiment, store: ResultStore, trials: int | None = None
                 ) -> tuple[list[Job], int]:
    """Jobs for seeds ``0..trials-1`` not yet stored, largest budgets first, and the total."""
    n = experiment.trials if trials is None else trials
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"trials: expected a positive integer, got {n!r}")
    done = store.finished(experiment.name)
    every = [Job(s, seed) for s in experiment.settings for seed in range(n)]
    todo = [j for j in every if (j.setting.key, j.seed) not in done]
    todo.sort(key=lambda j: -j.setting.budget)  # stable; long trials first shortens the tail
    return todo, len(every)


def run_experiment(
    experiment: Experiment,
    store: ResultStore,
    *,
    trials: int | None = None,
    workers: int | None = None,
    progress: bool = False,
    on_result: Callable[[TrialOutcome | Failure], None] | None = None,
    client: Any = None,
) -> RunSummary:
    """Run the trials of ``experiment`` that ``store`` does not hold yet.

    Args:
        experiment: The experiment (possibly narrowed with :meth:`Experiment.select`).
        store: Where each finished trial is committed as soon as it arrives.
        trials: Seeds ``0..trials-1`` per setting (default: the experiment's own).
        workers: Worker processes (default ``os.cpu_count()``); 1 runs in this process.
        progress: Show a tqdm progress bar.
        on_result: Called in the main process after each trial is stored (or its failure
            recorded).
        client: A ``dask.distributed.Client`` (or a scheduler address such as
            ``"tcp://host:8786"``): farm the trials out to its workers instead of a local
            process pool (``pip install lap3[dask]``). A trial whose worker dies is rerun on
            another (Dask's own rescheduling plus ``retries``); trials are stored here, in the
            main process, once each as they arrive.

    Returns:
        A :class:`RunSummary`; failed trials are in ``failures`` and are retried by a rerun.

    Raises:
        ValueError: on an unknown method or task, bad options, or bad ``trials``/``workers``.
    """
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers: expected a positive integer, got {workers!r}")
    jobs, total = pending_jobs(experiment, store, trials)
    summary = RunSummary(experiment.name, total=total, skipped=total - len(jobs))
    if not jobs:
        return summary
    validate(dataclasses.replace(experiment,
                                 settings=tuple(dict.fromkeys(j.setting for j in jobs))))

    from tqdm.auto import tqdm

    bar = tqdm(total=total, initial=summary.skipped, desc=experiment.name, unit="trial",
               disable=not progress)

    def handle(out: TrialOutcome | Failure) -> None:
        s = out.job.setting
        if isinstance(out, Failure):
            summary.failures.append(out)
            store.add_failure(experiment.name, s.key, out.job.seed, out.error)
            bar.set_postfix(failed=len(summary.failures))
        else:
            store.add_trial(experiment.name, s.key, out.job.seed, row=s.row, column=s.column,
                            config={**s.config, "seed": out.job.seed}, value=out.value,
                            regret=out.regret, nfev=out.nfev, trace=out.trace,
                            wall_s=out.wall_s, metrics=out.metrics)
            summary.completed += 1
        bar.update(1)
        if on_result is not None:
            on_result(out)

    try:
        if client is not None:
            from lap3.runner.dask_backend import run_on_dask

            run_on_dask(jobs, client, handle, _safe_trial)
        elif workers == 1:
            with _limit_loaded_threadpools():
                for job in jobs:
                    handle(_safe_trial(job))
        else:
            _run_pool(jobs, min(workers, len(jobs)), handle)
    finally:
        bar.close()
    return summary


def _run_pool(jobs: list[Job], workers: int,
              handle: Callable[[TrialOutcome | Failure], None]) -> None:
    """Run ``jobs`` on ``workers`` spawned processes, at most ``workers`` in flight (so an
    interrupt leaves no queued trial behind). A worker that dies (a crash, the OOM killer)
    fails only the trials in flight: a fresh pool takes the rest."""
    preload = _preload_modules([j.setting for j in jobs])
    ctx = multiprocessing.get_context("spawn")
    todo = list(reversed(jobs))
    with single_threaded_env():
        while todo:
            pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                       initializer=_init_worker, initargs=(preload,))
            inflight: dict[Future[TrialOutcome | Failure], Job] = {}
            try:
                while todo or inflight:
                    while todo and len(inflight) < workers:
                        job = todo.pop()
                        try:
                            inflight[pool.submit(_safe_trial, job)] = job
                        except BrokenProcessPool:
                            todo.append(job)
                            break
                    if not inflight:
                        break  # broken before anything ran: start a fresh pool
                    done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                    for fut in done:
                        job = inflight.pop(fut)
                        try:
                            out = fut.result()
                        except Exception as exc:  # the worker died, or a result won't unpickle
                            out = Failure(job, f"{type(exc).__name__}: {exc}")
                        handle(out)
            except BaseException:
                _terminate(pool)  # interrupted: stored trials stay, running ones are dropped
                raise
            pool.shutdown(wait=True)


def _terminate(pool: ProcessPoolExecutor) -> None:
    # No public way to stop running workers before Python 3.14 (terminate_workers).
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        with contextlib.suppress(Exception):
            proc.terminate()
