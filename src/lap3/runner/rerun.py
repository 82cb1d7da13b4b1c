"""Re-run a stored trial exactly, in this process, to get back its optimiser.

The results store keeps each trial's configuration and seed (:attr:`TrialRecord.config`) but not
the optimiser's state: its samples, partition tree and latent map. :func:`rerun_trial` rebuilds
the trial's :class:`~lap3.runner.execute.Job` from the record and runs it again through the same
code path as ``lap3 bench`` (:func:`~lap3.runner.execute.run_trial_with_optimizer`, one BLAS
thread as in the workers), so the re-run reproduces the stored value bit for bit and hands back
the finished optimiser, e.g. for the pictures of :mod:`lap3.runner.insight`.

Example::

    rec = store.records("synthetic-small")[0]
    rerun = rerun_trial(rec)
    if not rerun.reproduced:
        print(rerun.mismatch())
    rerun.optimizer.tree  # the partition the trial ended with (LaP3 / LaMCTS)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from lap3.base import Optimizer
from lap3.registry import get_optimizer_class
from lap3.runner.execute import (
    Job,
    TrialOutcome,
    _limit_loaded_threadpools,
    run_trial_with_optimizer,
)
from lap3.runner.experiments import Setting
from lap3.runner.records import TrialRecord

LAP3_METHODS = ("lap3", "lamcts")
"""Methods whose optimiser partitions its samples (a ``.tree`` and a ``.latent_map``)."""


class RerunMismatchWarning(UserWarning):
    """A re-run did not reproduce the stored value (another lap3/numpy/scikit-learn version,
    another machine's floating point, or a record that was edited)."""


def job_from_record(record: TrialRecord) -> Job:
    """The :class:`Job` a stored trial ran: its setting (from ``record.config``, with the
    record's labels) and its seed.

    Raises:
        ValueError: when the config lacks a field or does not describe a valid setting.
    """
    c = record.config
    missing = [k for k in ("task", "method", "budget") if k not in c]
    if missing:
        raise ValueError(f"trial config: missing {', '.join(missing)} (got keys {sorted(c)})")
    try:
        setting = Setting(str(c["task"]), tuple(dict(c.get("task_kwargs") or {}).items()),
                          str(c["method"]), tuple(dict(c.get("options") or {}).items()),
                          c["budget"], record.row, record.column)
    except TypeError as exc:
        raise ValueError(f"trial config: {exc}") from exc
    seed = c.get("seed", record.seed)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"trial config: seed must be a non-negative integer, got {seed!r}")
    return Job(setting, seed)


def _same(a: float | None, b: float | None) -> bool:
    """Exact equality, None and NaN alike (the store writes NaN as NULL)."""
    a_nan = a is None or math.isnan(a)
    b_nan = b is None or math.isnan(b)
    return (a_nan and b_nan) or (not a_nan and not b_nan and a == b)


@dataclass(frozen=True)
class Rerun:
    """A stored trial run again.

    Attributes:
        record: The stored trial.
        outcome: What the re-run produced (same fields as a stored trial).
        optimizer: The finished optimiser (for a planning trial, the planner's), or None.
    """

    record: TrialRecord
    outcome: TrialOutcome
    optimizer: Optimizer | None

    @property
    def value(self) -> float:
        """The re-run's best value."""
        return self.outcome.value

    @property
    def reproduced(self) -> bool:
        """Whether the re-run found exactly the stored value, with as many evaluations."""
        return _same(self.outcome.value, self.record.value) and self.outcome.nfev == self.record.nfev

    def mismatch(self) -> str:
        """One line describing how the re-run differs from the record ("" when it does not)."""
        if self.reproduced:
            return ""
        r = self.record
        return (f"{r.row} on {r.column}, seed {self.outcome.job.seed}: re-run found value "
                f"{self.outcome.value!r} in {self.outcome.nfev} evaluations, the store has "
                f"{r.value!r} in {r.nfev} (versions then: {_versions(r.versions)})")


def _versions(v: dict[str, Any]) -> str:
    return ", ".join(f"{k} {x}" for k, x in sorted(v.items()) if x is not None) or "unknown"


def rerun_trial(record: TrialRecord) -> Rerun:
    """Run a stored trial again, in this process, exactly as ``lap3 bench`` ran it.

    Args:
        record: A trial from :meth:`ResultStore.records`.

    Returns:
        A :class:`Rerun`: the outcome, the finished optimiser and whether the stored value was
        reproduced (:attr:`Rerun.reproduced`; this function does not warn).

    Raises:
        ValueError: for a config that no longer describes a valid trial (unknown task or
            method, bad options).
        lap3.minimize.ObjectiveError: when the task fails.
    """
    job = job_from_record(record)
    with _limit_loaded_threadpools():  # as in the workers: one BLAS/OpenMP thread
        outcome, opt = run_trial_with_optimizer(job)
    return Rerun(record, outcome, opt)


def is_partition_method(method: str) -> bool:
    """Whether ``method`` is LaP3-family: its optimiser keeps a partition tree (``lap3``,
    ``lamcts`` and any registered subclass of :class:`~lap3.optimizers.lap3.LaP3`)."""
    if method in LAP3_METHODS:
        return True
    from lap3.optimizers.lap3 import LaP3

    try:
        return issubclass(get_optimizer_class(method), LaP3)
    except ValueError:  # not registered here
        return False
