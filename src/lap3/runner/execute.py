"""Run an experiment: every (setting, seed) trial not yet stored, in a local process pool.

Trials run in worker processes (``spawn`` context, one BLAS/OpenMP thread each, since the
parallelism is across trials); results come back to the main process, which alone writes the
:class:`~lap3.runner.store.ResultStore`, committing each trial as it arrives. A failing trial is
recorded and reported at the end; it never loses the others.

Runners sharing one database (two ``lap3 bench`` on one ``--db``) split the work: each trial is
claimed in the store just before it is submitted (:meth:`ResultStore.claim`); a trial another
live runner has claimed is left to it and waited for, so that every runner ends with the whole
table; the claims of a runner that died are taken over (:data:`~lap3.runner.store.CLAIM_TIMEOUT_S`).

Each trial is one :func:`lap3.planning.episode.run_episode`: a planning task (e.g. a navigation
episode) is planned open-loop from its initial state, the best plan executed, and its outcome
(``success``, ``return``) stored with the trial.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import multiprocessing
import os
import time
import traceback
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any

from lap3.base import Optimizer
from lap3.planning.episode import PLANNER_OPTIONS, resolve_latent, run_episode
from lap3.registry import get_optimizer_class, make_optimizer
from lap3.runner.experiments import Experiment, Setting
from lap3.runner.store import ClaimOwner, ResultStore
from lap3.space import FloatArray
from lap3.tasks.registry import make_task, task_family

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
    artifacts: dict[str, Any] = field(default_factory=dict)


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
    shared: int = 0
    """Trials another runner sharing the database stored while this one ran."""

    @property
    def ok(self) -> bool:
        """Whether every trial is now stored."""
        return not self.failures


# -- one trial -------------------------------------------------------------------------------
def run_trial(job: Job) -> TrialOutcome:
    """Run one trial in this process (:func:`lap3.planning.episode.run_episode` with the
    setting's options and the trial's seed; a planning task is the episode of environment seed
    ``job.seed``)."""
    return run_trial_with_optimizer(job)[0]


def run_trial_with_optimizer(job: Job) -> tuple[TrialOutcome, Optimizer | None]:
    """:func:`run_trial`, also returning the finished optimiser (what the table cannot hold:
    its samples, partition tree and latent map; see :mod:`lap3.runner.rerun`).

    For a planning trial ``value`` and ``trace`` are the best return found and the best-so-far
    return after each rollout, and ``metrics`` the executed plan's outcome (``success``,
    ``return``, ...). A task with ``trial_artifacts(episode)`` adds its JSON data (molecules:
    the best SMILES) as ``artifacts``.
    """
    s = job.setting
    ep = run_episode(s.task, s.method, preset=None, budget=s.budget, seed=job.seed,
                     options=dict(s.options), task_options=dict(s.task_kwargs))
    out = TrialOutcome(job, ep.value, ep.regret, ep.nfev,
                       ep.trace if ep.regret is None else ep.trace - (ep.value - ep.regret),
                       float(ep.result.wall_time), ep.metrics)
    extra = getattr(ep.task_object, "trial_artifacts", None)
    if callable(extra):
        out = dataclasses.replace(out, artifacts=dict(extra(ep)))
    return out, ep.optimizer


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
            task = make_task(s.task, seed=0, **dict(s.task_kwargs))
            opts = {k: v for k, v in dict(s.options).items() if k not in PLANNER_OPTIONS}
            make_optimizer(s.method, task.space, seed=0, **resolve_latent(opts, task))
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

    def by_other(job: Job, error: str | None) -> None:
        if error is None:
            summary.shared += 1
        else:
            summary.failures.append(Failure(job, error))
            bar.set_postfix(failed=len(summary.failures))
        bar.update(1)

    feed = _Feed(experiment.name, store, jobs, by_other)

    def handle(out: TrialOutcome | Failure) -> None:
        s = out.job.setting
        if isinstance(out, Failure):
            summary.failures.append(out)
            store.add_failure(experiment.name, s.key, out.job.seed, out.error)
            store.release(experiment.name, s.key, out.job.seed, feed.owner, failed=True)
            bar.set_postfix(failed=len(summary.failures))
        else:
            store.add_trial(experiment.name, s.key, out.job.seed, row=s.row, column=s.column,
                            config={**s.config, "seed": out.job.seed}, value=out.value,
                            regret=out.regret, nfev=out.nfev, trace=out.trace,
                            wall_s=out.wall_s, metrics=out.metrics, artifacts=out.artifacts)
            store.release(experiment.name, s.key, out.job.seed, feed.owner)
            summary.completed += 1
        bar.update(1)
        if on_result is not None:
            on_result(out)

    try:
        with store.keep_claims(feed.owner):
            if client is not None:
                _run_dask(feed, client, handle)
            elif workers == 1:
                with _limit_loaded_threadpools():
                    while (job := feed.next()) is not None or feed.waiting:
                        if job is None:
                            feed.wait()
                        else:
                            handle(_safe_trial(job))
            else:
                _run_pool(feed, min(workers, len(jobs)), handle)
    finally:
        bar.close()
    return summary


POLL_S = 1.0
"""How often a runner waiting for trials another runner claimed looks at them again."""


class _Feed:
    """The pending jobs of one run, claimed in the store one at a time as they are taken
    (:meth:`next`), so that runners sharing the database split them. A job another live runner
    holds is watched (:meth:`wait`) until it is stored or failed there (``on_other(job, None
    or the error)``) or abandoned (its runner died: it is claimed and run here)."""

    def __init__(self, experiment: str, store: ResultStore, jobs: list[Job],
                 on_other: Callable[[Job, str | None], None]) -> None:
        self.experiment = experiment
        self.store = store
        self.owner = ClaimOwner.new()
        self.since = time.time()
        self.settings = list(dict.fromkeys(j.setting for j in jobs))
        self._todo = list(reversed(jobs))
        self._watched: list[Job] = []
        self._on_other = on_other

    def next(self) -> Job | None:
        """The next job, now claimed by this run; None when none can be claimed now."""
        while self._todo:
            job = self._todo.pop()
            state = self.store.claim(self.experiment, job.setting.key, job.seed, self.owner,
                                     since=self.since)
            if state == "claimed":
                return job
            if state == "running":
                self._watched.append(job)
            elif state == "done":
                self._on_other(job, None)
            else:
                self._on_other(job, self._failure(job))
        return None

    def take_all(self) -> list[Job]:
        """Every job that can be claimed now."""
        return list(iter(self.next, None))

    @property
    def waiting(self) -> bool:
        """Whether jobs held by other runners are not settled yet."""
        return bool(self._watched)

    def poll(self) -> None:
        """Look at the watched jobs again at the next :meth:`next`."""
        self._todo.extend(reversed(self._watched))
        self._watched = []

    def wait(self) -> None:
        """Sleep :data:`POLL_S`, then :meth:`poll`."""
        time.sleep(POLL_S)
        self.poll()

    def _failure(self, job: Job) -> str:
        errors = {(k, s): e for k, s, e in self.store.failures(self.experiment)}
        error = errors.get((job.setting.key, job.seed), "failed")
        return f"{error} (in another runner sharing the database)"


def _run_dask(feed: _Feed, client: Any, handle: Callable[[TrialOutcome | Failure], None]) -> None:
    """Claim every job that can be claimed and run them on Dask, until none is left."""
    from lap3.runner.dask_backend import run_on_dask

    while True:
        jobs = feed.take_all()
        if jobs:
            run_on_dask(jobs, client, handle, _safe_trial)
        elif feed.waiting:
            feed.wait()
        else:
            return


def _run_pool(feed: _Feed, workers: int,
              handle: Callable[[TrialOutcome | Failure], None]) -> None:
    """Run the feed's jobs on ``workers`` spawned processes, at most ``workers`` in flight (so
    an interrupt leaves no queued trial behind, and other runners can claim the rest). A worker
    that dies (a crash, the OOM killer) fails only the trials in flight: a fresh pool takes the
    rest."""
    preload = _preload_modules(feed.settings)
    ctx = multiprocessing.get_context("spawn")
    unsent: list[Job] = []  # claimed, not yet submitted (the pool broke)
    finished = False
    with single_threaded_env():
        while not finished:
            pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                       initializer=_init_worker, initargs=(preload,))
            inflight: dict[Future[TrialOutcome | Failure], Job] = {}
            try:
                while True:
                    while len(inflight) < workers:
                        job = unsent.pop() if unsent else feed.next()
                        if job is None:
                            break
                        try:
                            inflight[pool.submit(_safe_trial, job)] = job
                        except BrokenProcessPool:
                            unsent.append(job)
                            break
                    if not inflight:
                        if unsent:
                            break  # broken before anything ran: start a fresh pool
                        if not feed.waiting:
                            finished = True
                            break
                        feed.wait()
                        continue
                    done, _ = wait(inflight, timeout=POLL_S if feed.waiting else None,
                                   return_when=FIRST_COMPLETED)
                    if feed.waiting:
                        feed.poll()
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
