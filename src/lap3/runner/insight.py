"""Pictures of what a LaP3-family trial learnt, beside an experiment's table (``lap3 report
--insight``): the partition of a 2-D problem and the t-SNE of the sample latents coloured by
sampling time (figure 10).

The store holds no optimiser state, so each picture comes from a re-run
(:func:`lap3.runner.rerun.rerun_trial`) of one stored trial per task column: the first
LaP3-family row (``lap3``, ``lamcts`` or a subclass) with a stored trial, at its lowest seed (or a
given one). The re-run must reproduce the stored value; when it does not, a
:class:`~lap3.runner.rerun.RerunMismatchWarning` says so and the pictures show the re-run.
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from lap3.optimizers.lap3 import LaP3
from lap3.runner.experiments import Experiment
from lap3.runner.records import TrialRecord
from lap3.runner.report import _import_matplotlib, _slug
from lap3.runner.rerun import (
    Rerun,
    RerunMismatchWarning,
    is_partition_method,
    job_from_record,
    rerun_trial,
)
from lap3.runner.store import ResultStore
from lap3.space import FloatArray
from lap3.tasks.registry import make_task

MAX_WALL_S = 120.0
"""Default limit on a trial's stored wall seconds for it to be re-run."""

MAX_POINTS = 1000
"""Default cap on the samples shown by the t-SNE (t-SNE is quadratic in the point count)."""


def _print_note(msg: str) -> None:
    print(f"lap3: {msg}", file=sys.stderr)


def insight_records(experiment: Experiment, store: ResultStore,
                    seed: int | None = None) -> dict[str, TrialRecord]:
    """The trial to re-run per task column: the first LaP3-family row (display order) with a
    stored trial, at its lowest seed, or at ``seed``.

    Returns:
        ``{column: record}``; columns with no such trial are left out.
    """
    out: dict[str, TrialRecord] = {}
    for col in experiment.columns:
        for row in experiment.rows:
            s = experiment.setting(row, col)
            if s is None or not is_partition_method(s.method):
                continue
            recs = [r for r in store.records(experiment.name, s.key, with_trace=False)
                    if seed is None or r.seed == seed]
            if recs:
                out[col] = min(recs, key=lambda r: r.seed)
                break
    return out


def sample_latents(opt: LaP3) -> FloatArray:
    """The partition latent of every sample of a LaP3-family optimiser, shape (n, k), after a
    final :meth:`~lap3.optimizers.lap3.LaP3.rebuild` (so the latent map is fitted on all the
    samples; this replaces the optimiser's tree)."""
    opt.rebuild()
    view = opt.partition
    assert view is not None
    st = opt.store
    Z = np.asarray(view.latent_map.transform(st.X, st.features), dtype=float)
    return Z.reshape(st.n, -1)


def subsample(n: int, max_points: int) -> np.ndarray:
    """At most ``max_points`` indices of ``0..n-1``, evenly spread in time (deterministic)."""
    if n <= max_points:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, max_points).round().astype(np.intp))


def _contours(record: TrialRecord) -> Callable[[FloatArray], FloatArray] | None:
    """The trial's objective as f(X (n, 2)) -> (n,) for contour lines, or None."""
    job = job_from_record(record)
    s = job.setting
    task: Any = make_task(s.task, seed=job.seed, **dict(s.task_kwargs))
    if not bool(getattr(task, "vectorized", True)) or not hasattr(task, "space"):
        return None

    def f(X: FloatArray) -> FloatArray:
        out = task(X)
        return np.asarray(out[0] if isinstance(out, tuple) else out, dtype=float)

    return f


def _draw(rerun: Rerun, outdir: Path, title: str, max_points: int,
          note: Callable[[str], None], written: list[Path]) -> None:
    """Write the partition (2-D, latent computable from x) and t-SNE pictures of one re-run,
    appending each file to ``written`` as soon as it exists."""
    from lap3.pictures import plot_latent_tsne, plot_partition_2d

    opt = rerun.optimizer
    col = rerun.record.column
    slug = _slug(col)
    if not isinstance(opt, LaP3):
        note(f"insight: {col}: the optimiser keeps no partition; no pictures")
        return
    if opt.dim == 2:
        if opt.partition is None:
            opt.rebuild()  # the run ended before its first partition
        view = opt.partition
        assert view is not None
        if view.latent_map.uses_features:
            note(f"insight: {col}: the partition latent uses rollout features; no partition "
                 "picture")
        else:
            written.append(plot_partition_2d(
                opt, outdir / f"{slug}-partition.png", objective=_contours(rerun.record),
                title=f"{title}\n(red: selected leaf, star: best)"))
    Z = sample_latents(opt)  # after the partition picture: a rebuild replaces the tree
    if len(Z) < 5:
        note(f"insight: {col}: {len(Z)} samples, too few for a t-SNE")
        return
    idx = subsample(len(Z), max_points)
    shown = f"{len(idx)} of {len(Z)}" if len(idx) < len(Z) else f"{len(Z)}"
    written.append(plot_latent_tsne(Z[idx], outdir / f"{slug}-tsne.png", times=idx.astype(float),
                                    seed=0, title=f"{title}\nt-SNE of {shown} sample latents"))


def write_insight(experiment: Experiment, store: ResultStore, outdir: str | Path, *,
                  seed: int | None = None, max_wall_s: float = MAX_WALL_S,
                  max_points: int = MAX_POINTS,
                  note: Callable[[str], None] | None = None) -> list[Path]:
    """Re-run one LaP3-family trial per task column and draw what it learnt.

    For each column with a stored trial of a LaP3-family method (see :func:`insight_records`),
    the trial is re-run in this process and checked against the store, then written:
    ``<outdir>/<column>-partition.png`` (2-D search spaces: regions, samples, selected leaf,
    :func:`lap3.pictures.plot_partition_2d`) and ``<outdir>/<column>-tsne.png`` (t-SNE of the
    partition latent of the samples, at most ``max_points`` of them, coloured by sampling time,
    :func:`lap3.pictures.plot_latent_tsne`).

    Args:
        experiment: The experiment.
        store: Its stored trials.
        outdir: Folder of the PNGs (that of :func:`~lap3.runner.report.write_plots`).
        seed: Re-run this seed (default: the lowest stored).
        max_wall_s: Skip trials whose stored wall time is longer (seconds), with a note.
        max_points: Cap on the t-SNE's points (evenly spaced in sampling time).
        note: Receives one-line notes on skipped columns (default: printed to stderr).

    Returns:
        The files written.

    Warns:
        RerunMismatchWarning: when a re-run does not reproduce its stored value (the pictures
            are still drawn, from the re-run).

    Raises:
        MissingDependencyError: when matplotlib is not installed (``pip install lap3[plots]``).
    """
    _import_matplotlib()
    say = note or _print_note
    outdir = Path(outdir)
    picked = insight_records(experiment, store, seed)
    if not picked:
        which = f" at seed {seed}" if seed is not None else ""
        say(f"insight: {experiment.name}: no stored trial of a LaP3-family method{which}; "
            "no pictures")
        return []
    written: list[Path] = []
    for col, rec in picked.items():
        where = f"{rec.row} on {col}, seed {rec.seed}"
        if rec.wall_s > max_wall_s:
            say(f"insight: skipped {where}: it took {rec.wall_s:.3g} s to run, above the "
                f"limit of {max_wall_s:g} s")
            continue
        try:
            rerun = rerun_trial(rec)
        except (ValueError, ImportError, RuntimeError) as exc:
            say(f"insight: cannot re-run {where}: {type(exc).__name__}: {_first_line(exc)}")
            continue
        if not rerun.reproduced:
            warnings.warn(f"{experiment.name}: not reproduced: {rerun.mismatch()}; the "
                          "pictures show the re-run", RerunMismatchWarning, stacklevel=2)
        try:
            _draw(rerun, outdir, where, max_points, say, written)
        except ValueError as exc:
            say(f"insight: no pictures of {where}: {_first_line(exc)}")
    return written


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else ""
