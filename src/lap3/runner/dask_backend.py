"""Running an experiment's trials on a Dask cluster (``pip install lap3[dask]``).

``lap3 bench NAME --scheduler tcp://host:8786`` or ``run_experiment(..., client=Client(...))``.
Each trial is one Dask task (``pure=False``: a rerun recomputes). The results come back to the
calling process, which stores each trial once, as it arrives, exactly as with the local pool, so an
interrupted run resumes. A worker that dies mid-trial is handled by Dask: the scheduler reschedules
its tasks on the remaining (or restarted) workers, and ``retries`` covers a task that itself
fails transiently; a trial that still fails is recorded as a failure and retried by a rerun.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

RETRIES = 2
"""Extra attempts Dask makes for a task that raised (worker deaths are rescheduled anyway)."""


def connect(scheduler: Any) -> tuple[Any, bool]:
    """A ``Client`` for ``scheduler`` (a Client, or an address); (client, whether we own it).

    Raises:
        ImportError: with the extra to install when ``distributed`` is missing.
    """
    try:
        from distributed import Client
    except ImportError as exc:
        raise ImportError("Dask needs the dask extra: pip install 'lap3[dask]'") from exc
    if isinstance(scheduler, Client):
        return scheduler, False
    return Client(str(scheduler)), True


def run_on_dask(jobs: list[Any], scheduler: Any, handle: Callable[[Any], None],
                trial: Callable[[Any], Any]) -> None:
    """Submit every job as a task and ``handle`` each outcome as it completes.

    Args:
        jobs: The pending :class:`~lap3.runner.execute.Job` list.
        scheduler: A ``dask.distributed.Client`` or a scheduler address.
        handle: Stores an outcome (called in this process, once per job).
        trial: The picklable function that runs one job and never raises (a failure is
            returned as a :class:`~lap3.runner.execute.Failure`).
    """
    from distributed import as_completed

    from lap3.runner.execute import Failure

    client, own = connect(scheduler)
    try:
        futures = {client.submit(trial, job, pure=False, retries=RETRIES): job for job in jobs}
        for fut in as_completed(list(futures)):
            job = futures[fut]
            try:
                out = fut.result()
            except Exception as exc:  # the task kept failing (e.g. killed workers every time)
                out = Failure(job, f"{type(exc).__name__}: {exc}")
            handle(out)
    finally:
        if own:
            client.close()
