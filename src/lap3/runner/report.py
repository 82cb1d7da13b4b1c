"""The paper-style table, plots and CSV export of an experiment's stored trials.

Cells are "mean ± s.e." of the final regret over trials (s.e. = std / sqrt(n), ddof=1), as in
the appendix tables; the paper's values are printed under ours where recorded. Planning
experiments (``kind="plan"``) show the success percentage and the mean executed return instead,
and rows the paper reports for methods lap3 does not run. Plots show the best-so-far regret (or
return) against evaluations: the median over trials with the interquartile band; planning
experiments also get a bar chart of success rates beside the paper's.
"""

from __future__ import annotations

import csv
import math
import re
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lap3.runner.experiments import Experiment, Reference
from lap3.runner.records import TrialRecord
from lap3.runner.store import ResultStore
from lap3.space import FloatArray

MISSING = "—"


class MissingDependencyError(ImportError):
    """An optional dependency (an extra of the lap3 package) is not installed."""


@dataclass(frozen=True)
class CellStats:
    """Summary of one table cell over its stored trials."""

    row: str
    column: str
    n: int
    mean: float
    se: float
    median: float
    median_wall_s: float


def cell_records(experiment: Experiment, store: ResultStore,
                 with_trace: bool = False) -> dict[tuple[str, str], list[TrialRecord]]:
    """Stored trials per (row, column) of the experiment, matched by setting key."""
    by_key: dict[str, list[TrialRecord]] = {}
    for r in store.records(experiment.name, with_trace=with_trace):
        by_key.setdefault(r.setting_key, []).append(r)
    return {(s.row, s.column): by_key.get(s.key, []) for s in experiment.settings}


def _metric(r: TrialRecord, metric: str) -> float:
    if metric == "score":
        return math.nan if r.score is None else float(r.score)
    if metric == "success":
        return 100.0 * float(r.metrics.get("success", math.nan))
    return float(r.metrics.get(metric, math.nan))


def summarize(experiment: Experiment, store: ResultStore,
              metric: str = "score") -> dict[tuple[str, str], CellStats]:
    """Statistics of every cell with at least one stored trial.

    Args:
        experiment: The experiment.
        store: The results.
        metric: ``"score"`` (regret, or value without an optimum), ``"success"`` (in %) or
            another per-trial metric such as ``"return"``.
    """
    out = {}
    for (row, col), recs in cell_records(experiment, store).items():
        scores = np.array([_metric(r, metric) for r in recs], dtype=float)
        if scores.size == 0:
            continue
        n = int(scores.size)
        se = float(np.std(scores, ddof=1) / math.sqrt(n)) if n > 1 else math.nan
        out[(row, col)] = CellStats(row, col, n, float(np.mean(scores)), se,
                                    float(np.median(scores)),
                                    float(np.median([r.wall_s for r in recs])))
    return out


def fmt(x: float, digits: int = 3) -> str:
    """A number with ``digits`` significant digits (scientific when very large or small)."""
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if x != 0 and (abs(x) >= 1e4 or abs(x) < 1e-3):
        return f"{x:.{digits - 1}e}"
    return f"{x:.{digits}g}"


def _mean_se(mean: float, se: float) -> str:
    """``mean ± s.e.`` (the s.e. to two digits; the mean alone from a single trial)."""
    return f"{fmt(mean)} ± {fmt(se, 2)}" if not math.isnan(se) else fmt(mean)


def _paper(ref: Reference | None) -> str:
    """A reference value as the paper prints it."""
    if ref is None:
        return ""
    return f"{ref.mean:g}" if math.isnan(ref.se) else f"{ref.mean:g} ± {ref.se:g}"


def _render(header: list[str], lines: list[list[str]]) -> list[str]:
    widths = [max(len(r[i]) for r in [header, *lines]) for i in range(len(header))]
    def line(cells: list[str]) -> str:
        first = cells[0].ljust(widths[0])
        rest = [c.rjust(w) for c, w in zip(cells[1:], widths[1:], strict=True)]
        return "  ".join([first, *rest]).rstrip()
    rule = "-" * len(line(header))
    return [line(header), rule, *(line(r) for r in lines)]


def format_table(experiment: Experiment, store: ResultStore) -> str:
    """The experiment's results as text: regret mean ± s.e. (with the paper's values), median
    regret and median wall seconds per trial; rows are methods, columns tasks. Planning
    experiments: success % and mean return (± s.e.) and median wall seconds."""
    if experiment.kind == "plan":
        return _format_plan_table(experiment, store)
    stats = summarize(experiment, store)
    rows, cols = experiment.rows, experiment.columns
    counts = Counter(st.n for st in stats.values())
    usual = counts.most_common(1)[0][0] if counts else experiment.trials
    has_setting = {(s.row, s.column) for s in experiment.settings}

    def cell(row: str, col: str, what: str) -> str:
        if (row, col) not in has_setting:
            return ""
        st = stats.get((row, col))
        if st is None:
            return MISSING
        text = {"mean": _mean_se(st.mean, st.se), "median": fmt(st.median),
                "wall": f"{st.median_wall_s:.3g}"}[what]
        return text + (f" [n={st.n}]" if st.n != usual and what == "mean" else "")

    src = f"; paper: {experiment.source}" if experiment.source and experiment.reference else ""
    out = [f"{experiment.name}: {experiment.description}", ""]
    plural = "s" if usual != 1 else ""
    out.append(f"Final regret, mean ± s.e. over {usual} trial{plural}{src}")
    lines = []
    for row in rows:
        lines.append([row, *(cell(row, c, "mean") for c in cols)])
        refs = [experiment.reference_for(row, c) for c in cols]
        if any(r is not None for r in refs):
            lines.append(["  (paper)", *(_paper(r) for r in refs)])
    out += _render(["method", *cols], lines)
    for title, what in (("Median final regret", "median"),
                        ("Median wall seconds per trial", "wall")):
        out += ["", title]
        out += _render(["method", *cols], [[row, *(cell(row, c, what) for c in cols)]
                                           for row in rows])
    out += _footer(experiment, store, stats, counts, usual)
    return "\n".join(out)


def _format_plan_table(experiment: Experiment, store: ResultStore) -> str:
    success = summarize(experiment, store, "success")
    returns = summarize(experiment, store, "return")
    rows, cols = experiment.display_rows, experiment.columns
    counts = Counter(st.n for st in success.values())
    usual = counts.most_common(1)[0][0] if counts else experiment.trials
    has_setting = {(s.row, s.column) for s in experiment.settings}
    run_rows = set(experiment.rows)

    def cell(stats: dict[tuple[str, str], CellStats], row: str, col: str, what: str) -> str:
        if (row, col) not in has_setting:
            return ""
        st = stats.get((row, col))
        if st is None:
            return MISSING
        if what == "wall":
            return f"{st.median_wall_s:.3g}"
        return _mean_se(st.mean, st.se) + (f" [n={st.n}]" if st.n != usual else "")

    src = f"; paper: {experiment.source}" if experiment.source and experiment.reference else ""
    plural = "s" if usual != 1 else ""
    titles = {"success": "Success %, mean ± s.e.", "return": "Mean return of the executed plan, ± s.e."}
    first, second = (success, returns) if experiment.primary == "success" else (returns, success)
    other = "return" if experiment.primary == "success" else "success"
    out = [f"{experiment.name}: {experiment.description}", "",
           f"{titles[experiment.primary]} over {usual} trial{plural} (trial i = environment seed i){src}"]
    lines = []
    for row in rows:
        refs = [experiment.reference_for(row, c) for c in cols]
        if row not in run_rows:  # a method lap3 does not run: the paper's values only
            lines.append([f"{row} (paper only)", *(_paper(r) for r in refs)])
            continue
        lines.append([row, *(cell(first, row, c, "mean") for c in cols)])
        if any(r is not None for r in refs):
            lines.append(["  (paper)", *(_paper(r) for r in refs)])
    out += _render(["method", *cols], lines)
    for title, stats, what in ((titles[other], second, "mean"),
                               ("Median wall seconds per trial", success, "wall")):
        out += ["", title]
        out += _render(["method", *cols], [[row, *(cell(stats, row, c, what) for c in cols)]
                                           for row in experiment.rows])
    out += _footer(experiment, store, success, counts, usual)
    return "\n".join(out)


def _footer(experiment: Experiment, store: ResultStore, stats: dict[tuple[str, str], CellStats],
            counts: Counter[int], usual: int) -> list[str]:
    """The lines under a table: trials stored, the [n=k] legend, failed trials."""
    n_stored = sum(st.n for st in stats.values())
    out = ["", f"{n_stored} trials stored; {MISSING} = no results yet"
           + (f"; [n=k] = cell with k trials (others have {usual})" if len(counts) > 1 else "")]
    failed = store.failures(experiment.name)
    if failed:
        out.append(f"{len(failed)} trial(s) failed and are not in the table; rerun the "
                   "experiment to retry them")
    return out


def _slug(label: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", label.lower()).strip("-") or "task"


def _stack(traces: list[FloatArray]) -> FloatArray:
    """Traces as one (trials, evaluations) array; short ones padded with their last value."""
    n = max(t.size for t in traces)
    return np.stack([np.pad(t, (0, n - t.size), mode="edge") if 0 < t.size < n
                     else t for t in traces if t.size > 0])


def _import_matplotlib() -> Any:
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise MissingDependencyError(
            "plots need matplotlib, which is not installed: pip install lap3[plots]") from exc
    return Figure, FigureCanvasAgg


def write_plots(experiment: Experiment, store: ResultStore, outdir: str | Path) -> list[Path]:
    """Write one PNG per task column: best-so-far regret vs evaluations, one line per method
    (median over trials) with its interquartile band, log y axis.

    Planning experiments: the best-so-far return (linear axis), and ``success.png``, the
    success % per task and method (± s.e.) beside the paper's values (hatched). Molecule
    experiments: also ``COLUMN-ROW-molecules.png``, each cell's best molecules (RDKit).

    Returns:
        The files written (columns without stored trials are skipped).

    Raises:
        MissingDependencyError: when matplotlib is not installed (``pip install lap3[plots]``).
    """
    Figure, FigureCanvasAgg = _import_matplotlib()  # noqa: N806 - classes
    outdir = Path(outdir)
    cells = cell_records(experiment, store, with_trace=True)
    written = []
    for col in experiment.columns:
        lines = [(row, cells[(row, col)]) for row in experiment.rows
                 if cells.get((row, col)) and any(r.trace.size for r in cells[(row, col)])]
        if not lines:
            continue
        fig = Figure(figsize=(6.4, 4.4), dpi=100)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        log = all(r.regret is not None for _, recs in lines for r in recs)
        for row, recs in lines:
            Y = _stack([r.trace for r in recs])
            if log:
                Y = np.maximum(Y, 1e-12)  # a regret of exactly 0 still shows on a log axis
            x = np.arange(1, Y.shape[1] + 1)
            with np.errstate(invalid="ignore"):
                q25, med, q75 = np.percentile(Y, [25, 50, 75], axis=0)
            (ln,) = ax.plot(x, med, label=f"{row} (n={Y.shape[0]})", lw=1.5)
            ax.fill_between(x, q25, q75, color=ln.get_color(), alpha=0.2, lw=0)
        if log:
            ax.set_yscale("log")
        ax.set_xlabel("evaluations")
        ax.set_ylabel("best-so-far regret" if log else "best-so-far return"
                      if experiment.kind == "plan" else "best-so-far value")
        ax.set_title(f"{experiment.name}: {col} (median, IQR band)")
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize="small")
        fig.tight_layout()
        outdir.mkdir(parents=True, exist_ok=True)
        path = outdir / f"{_slug(col)}.png"
        fig.savefig(path)
        written.append(path)
    if experiment.kind == "plan":
        bars = _success_bars(experiment, store, outdir, Figure, FigureCanvasAgg)
        if bars is not None:
            written.append(bars)
    written += _molecule_grids(experiment, store, outdir)
    return written


def _molecule_grids(experiment: Experiment, store: ResultStore, outdir: Path) -> list[Path]:
    """``COLUMN-ROW-molecules.png`` per cell whose trials stored molecules (artifact ``top``):
    the cell's best distinct molecules over all its trials, an RDKit grid."""
    pools: dict[tuple[str, str], list[Any]] = {}
    for r in store.records(experiment.name, with_trace=False):
        if r.artifacts.get("top"):
            pools.setdefault((r.column, r.row), []).extend(r.artifacts["top"])
    if not pools:
        return []
    from lap3.molecules.pictures import draw_best

    outdir.mkdir(parents=True, exist_ok=True)
    return [p for (col, row), pairs in sorted(pools.items())
            if (p := draw_best(pairs, outdir / f"{_slug(col)}-{_slug(row)}-molecules.png",
                               title=f"{col}, {row}")) is not None]


def _success_bars(experiment: Experiment, store: ResultStore, outdir: Path, figure_cls: Any,
                  canvas_cls: Any) -> Path | None:
    stats = summarize(experiment, store, "success")
    if not stats:
        return None
    rows, cols = experiment.rows, experiment.columns
    fig = figure_cls(figsize=(max(6.4, 1.6 * len(cols) * max(1, len(rows)) / 3), 4.4), dpi=100)
    canvas_cls(fig)
    ax = fig.add_subplot()
    width = 0.8 / max(1, len(rows))
    x = np.arange(len(cols))
    for i, row in enumerate(rows):
        means = [stats[(row, c)].mean if (row, c) in stats else np.nan for c in cols]
        ses = [stats[(row, c)].se if (row, c) in stats else np.nan for c in cols]
        pos = x - 0.4 + (i + 0.5) * width
        ax.bar(pos, means, width * 0.9, yerr=np.nan_to_num(ses), label=row, capsize=2)
        refs = [experiment.reference_for(row, c) for c in cols]
        paper = [r.mean if r is not None and experiment.primary == "success" else np.nan for r in refs]
        if not all(np.isnan(paper)):
            ax.scatter(pos, paper, marker="_", s=200, color="black", linewidths=2, zorder=3)
    ax.set_xticks(x, cols)
    ax.set_ylim(0, 100)
    ax.set_ylabel("success %")
    ax.set_title(f"{experiment.name}: success % (bars: lap3, dashes: paper)")
    ax.legend(fontsize="small", ncol=2)
    fig.tight_layout()
    outdir.mkdir(parents=True, exist_ok=True)
    path = outdir / "success.png"
    fig.savefig(path)
    return path


CSV_FIELDS = ("experiment", "row", "column", "task", "task_kwargs", "method", "options",
              "budget", "seed", "value", "regret", "nfev", "wall_s", "created", "lap3_version",
              "setting_key", "metrics", "artifacts")


def write_csv(experiment: Experiment, store: ResultStore, path: str | Path) -> int:
    """Export every stored trial of the experiment (one line each, no traces).

    Returns:
        The number of trials written.
    """
    import json

    recs = store.records(experiment.name, with_trace=False)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
        w.writeheader()
        for r in recs:
            c = r.config
            w.writerow({
                "experiment": r.experiment, "row": r.row, "column": r.column,
                "task": c.get("task"), "task_kwargs": json.dumps(c.get("task_kwargs", {})),
                "method": c.get("method"), "options": json.dumps(c.get("options", {})),
                "budget": c.get("budget"), "seed": r.seed, "value": r.value,
                "regret": r.regret, "nfev": r.nfev, "wall_s": r.wall_s, "created": r.created,
                "lap3_version": r.versions.get("lap3"), "setting_key": r.setting_key,
                "metrics": json.dumps(r.metrics, sort_keys=True),
                "artifacts": json.dumps(r.artifacts, sort_keys=True),
            })
    return len(recs)
