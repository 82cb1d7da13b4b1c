"""The control experiments (appendix C, table 3; docs/tasks.md §12), ``lap3 bench NAME``.

A trial is one MPC episode of environment seed i (:class:`lap3.tasks.control.ControlTask`):
plan 30 steps, execute 5, replan, with the setting's budget of rollouts per replanning step; the
table reports the mean episode return. ``table3`` plans in the true simulator (the oracle
setting). The paper's rows are PETS(RS), PETS(CEM) and LaP3, and its text mixes the oracle and
the learned-model setting; its values are printed beside ours as the reference of the same-named
rows for comparison in kind only (its episode lengths and budgets are not given; ours are at
most 300 steps, 200 rollouts per replan).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from lap3.optimizers.presets import preset
from lap3.runner.experiments import Experiment, Reference, Setting, register_experiment

CONTROL_COLUMNS = ("swimmer", "acrobot", "hopper", "pendulum", "halfcheetah", "reacher", "pusher",
                   "ant", "inverted_pendulum", "walker2d")
"""Table 3's tasks in its order (:data:`lap3.envs.control_sims.CONTROL_TASKS`, written out so
that registering the tables needs no MuJoCo)."""
TASK_STEPS = {"reacher": 50, "pusher": 100, "pendulum": 200, "acrobot": 200}
"""Episode lengths of the tasks that end before 1000 steps (Gymnasium's ``max_episode_steps``;
written out so that registering the tables needs no MuJoCo)."""
CONTROL_STEPS = 300
"""Steps per episode in the tables, at most the task's own (the paper does not give its own)."""
CONTROL_BUDGET = 200
"""Rollouts per replanning step in the tables (2 CPU cores; the paper does not give its own)."""
CONTROL_TRIALS = 8

PAPER_TABLE3: dict[str, tuple[tuple[float, float], ...]] = {
    "RS": ((12.92, 7.92), (-41.93, 2.17), (-1525.39, 222.43), (130.14, 28.39), (497.03, 121.72),
           (-1165.59, 12.04), (-220.58, 2.94), (1330.81, 113.17), (-11.87, 10.43),
           (-1204.94, 344.70)),
    "CEM": ((-6.87, 1.30), (-24.77, 7.63), (-2102.57, 136.35), (153.05, 12.00), (271.01, 165.08),
            (-36.45, 2.87), (-90.70, 7.29), (1405.56, 46.94), (-4.84, 5.29), (-2036.28, 213.41)),
    "LaP3": ((10.82, 8.47), (6.29, 10.29), (-1205.01, 167.52), (153.70, 38.02), (3942.47, 400.01),
             (-40.31, 5.05), (-103.42, 2.91), (1033.46, 148.87), (-0.30, 0.09), (-53.25, 987.53)),
}
"""Table 3 (mean return ± s.e.; rows PETS(RS), PETS(CEM), LaP3 in the paper)."""

Row = tuple[str, str, Mapping[str, Any]]
"""``(row label, method, options)``."""


def _row(label: str, method: str, name: str = "recommended", **extra: Any) -> Row:
    p = preset(name, method, "control")
    return (label, method, {**p.method, **p.planner, **extra})


def episode_steps(task: str, steps: int = CONTROL_STEPS) -> int:
    """``steps``, at most the task's own episode length."""
    return min(steps, TASK_STEPS.get(task, 1000))


def control_grid(rows: Sequence[Row], tasks: Sequence[str] = CONTROL_COLUMNS,
                 budget: int = CONTROL_BUDGET, steps: int = CONTROL_STEPS) -> tuple[Setting, ...]:
    """Settings of a control table: one per (row, task), episodes of at most ``steps``."""
    return tuple(Setting(t, (("episode_steps", episode_steps(t, steps)),), method,
                         tuple(opts.items()), budget, row, t)
                 for row, method, opts in rows for t in tasks)


ROWS: tuple[Row, ...] = (_row("RS", "random"), _row("CEM", "cem"),
                         _row("iCEM", "icem", noise_beta=0.25), _row("LaP3", "lap3"))
"""iCEM with noise colour 0.25: with its default 2 it trailed CEM by far on halfcheetah (537 +-
89 against 1301 +- 113 over 8 seeds, 300 steps, 200 rollouts per replan)."""


def _register(name: str, description: str, rows: Sequence[Row], trials: int = CONTROL_TRIALS,
              **grid: Any) -> None:
    tasks = grid.get("tasks", CONTROL_COLUMNS)
    refs = tuple(Reference(row, c, m, s) for row, vals in PAPER_TABLE3.items()
                 for c, (m, s) in zip(CONTROL_COLUMNS, vals, strict=True) if c in tasks)
    register_experiment(Experiment(
        name=name, description=description, settings=control_grid(rows, **grid), trials=trials,
        reference=refs, source="appendix, table 3: mean return (PETS(RS), PETS(CEM), LaP3)",
        kind="plan", primary="return"))


_register("table3", "MuJoCo and classic control by MPC in the true simulator (appendix table 3): "
          "RS, CEM, iCEM, LaP3, 200 rollouts per replan, episodes of at most 300 steps, mean "
          "episode return", ROWS)
_register("table3-small", "MPC on pendulum and inverted_pendulum, 100-step episodes, 2 trials "
          "(a quick demo)", ROWS, trials=2, tasks=("pendulum", "inverted_pendulum"), budget=100,
          steps=100)
