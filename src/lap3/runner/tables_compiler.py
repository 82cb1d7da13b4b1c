"""The compiler experiments (docs/tasks.md §10; appendix tables 8, 14, 18), ``lap3 bench NAME``.

A trial runs 50 pass sequences of 45 passes on one program with one method and keeps the best
(the environment is deterministic; trials differ by the method's seed). The runner's table
reports the mean return, the fraction of the -O0 instruction count saved, and as "success" the
share of trials at or below -O3; ``benchmarks/bench_compiler.py`` prints the instruction counts
themselves with each method's ratio to -O3. Registering these needs no toolchain: it is checked
when a trial builds its task.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from lap3.envs.compiler.environment import PROGRAMS
from lap3.optimizers.presets import preset
from lap3.runner.experiments import Experiment, Setting, register_experiment
from lap3.tasks.compiler import BUDGET, PREFIX

COMPILER_TRIALS = 8
"""Trials per method and program (the paper ran one: the task is deterministic, the methods not)."""

Row = tuple[str, str, Mapping[str, Any], Mapping[str, Any]]
"""``(row label, method, options, task kwargs)``."""


def _row(label: str, method: str, **extra: Any) -> Row:
    p = preset("paper", method, "compiler")
    opts = {**p.method, **p.planner, **extra}
    kw = dict(p.task)
    if opts.get("latent") == "x":
        kw["latent"] = "none"
    return (label, method, opts, kw)


def compiler_grid(rows: Sequence[Row], programs: Sequence[str] = PROGRAMS,
                  budget: int = BUDGET) -> tuple[Setting, ...]:
    """Settings of a compiler table: one per (row, program)."""
    return tuple(Setting(PREFIX + prog, tuple(kw.items()), method, tuple(opts.items()), budget,
                         row, prog) for row, method, opts, kw in rows for prog in programs)


LAP3_ROW = _row("LaP3", "lap3")
BASELINE_ROWS = (_row("RS", "random"), _row("CMA-ES", "cmaes"), _row("OpenTuner", "opentuner"),
                 _row("NGOpt", "nevergrad"))


def _register(name: str, description: str, rows: Sequence[Row], table: int | None,
              trials: int = COMPILER_TRIALS, **grid: Any) -> None:
    register_experiment(Experiment(
        name=name, description=description, settings=compiler_grid(rows, **grid), trials=trials,
        source=f"appendix, table {table}: execution cycles, 1 trial" if table else "",
        kind="plan", primary="return"))


_register("table8", "Compiler phase ordering, appendix table 8: fraction of -O0's executed "
          "instructions saved (success: at or below -O3)", [*BASELINE_ROWS, LAP3_ROW], table=8)
_register("table14", "Compiler phase ordering: max vs mean UCB, appendix table 14",
          [_row("LaP3-mean", "lap3", node_value="mean"), LAP3_ROW], table=14)
_register("table18", "Compiler phase ordering: partition latent vs none, appendix table 18",
          [_row("LaP3-nolatent", "lap3", latent="x"), LAP3_ROW], table=18)
_register("compiler-small", "Compiler phase ordering, 10 sequences on qsort, 2 trials (a quick "
          "demo)", [_row("RS", "random"), LAP3_ROW], table=None, trials=2, budget=10,
          programs=("qsort",))
