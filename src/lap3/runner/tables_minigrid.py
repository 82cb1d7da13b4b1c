"""The MiniGrid experiments (docs/tasks.md §8; appendix tables 13, 17, 19), ``lap3 bench NAME``.

Trial i plans environment seed i open-loop over the logits of every step with 2000 rollouts and
executes the best plan; the tables report the mean return (the paper's metric) with the success
rate beside it. Importing :mod:`lap3.runner` registers them and the ``minigrid`` task family (its
tasks list as unavailable until the ``minigrid`` extra is installed).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from lap3.envs.minigrid_tasks import TASKS
from lap3.optimizers.presets import preset
from lap3.runner.experiments import Experiment, Reference, Setting, register_experiment
from lap3.tasks.minigrid import ABLATIONS

MINIGRID_TASKS = tuple(TASKS)
MINIGRID_BUDGET = 2000
MINIGRID_TRIALS = 256  # the paper's; `--trials 64` for the benchmark's estimate
_SOURCE = "appendix, table {}: mean return over 256 trials"



def method_preset(method: str) -> dict[str, Any]:
    """The paper's options of ``method`` on the MiniGrid tasks (:mod:`lap3.optimizers.presets`),
    with its planner options (LaP3: one candidate per selection, docs/protocol.md §5)."""
    p = preset("paper", method, "minigrid")
    return {**p.method, **p.planner}

Row = tuple[str, str, Mapping[str, Any], Mapping[str, Any]]
"""``(row label, method, options, task kwargs)``."""
NO_FEATURES: Mapping[str, Any] = {"latent": "none"}


def minigrid_grid(rows: Sequence[Row], budget: int = MINIGRID_BUDGET,
                  tasks: Sequence[str] = MINIGRID_TASKS) -> tuple[Setting, ...]:
    """Settings of a MiniGrid table: one per (row, task)."""
    return tuple(Setting(t, tuple(kw.items()), method, tuple(opts.items()), budget, row, t)
                 for row, method, opts, kw in rows for t in tasks)


def _refs(table: Mapping[str, Sequence[tuple[float, float]]]) -> tuple[Reference, ...]:
    return tuple(Reference(row, c, m, s) for row, vals in table.items()
                 for c, (m, s) in zip(MINIGRID_TASKS, vals, strict=True))


LAP3_ROW: Row = ("LaP3", "lap3", method_preset("lap3"), {})
BASELINE_ROWS: tuple[Row, ...] = (
    ("CEM", "cem", method_preset("cem"), NO_FEATURES),
    ("CMA-ES", "cmaes", method_preset("cmaes"), NO_FEATURES),
    ("RS", "random", method_preset("random"), NO_FEATURES),
)
MEAN_ROW: Row = ("LaP3-mean", "lap3", {**method_preset("lap3"), **ABLATIONS["mean"]}, {})
NOLATENT_ROW: Row = ("LaP3-nolatent", "lap3", {**method_preset("lap3"), **ABLATIONS["nolatent"]},
                     NO_FEATURES)
PHIH_ROW: Row = ("LaP3-latent Φh", "lap3", {**method_preset("lap3"), **ABLATIONS["phih"]}, {})

PAPER_RETURNS: dict[str, list[tuple[float, float]]] = {  # mean return ± s.e., 256 trials
    "LaP3": [(0.95, 0.03), (0.46, 0.13), (-2.27, 0.09), (-4.37, 0.13), (-11.68, 0.75), (-113.53, 4.49)],
    "LaP3-mean": [(0.98, 0.02), (0.25, 0.13), (-2.36, 0.09), (-4.36, 0.12), (-11.78, 0.77),
                  (-114.63, 4.53)],
    "LaP3-latent Φh": [(0.97, 0.02), (0.48, 0.11), (-2.19, 0.15), (-4.22, 0.13), (-10.68, 0.68),
                       (-112.72, 4.46)],
}
"""The paper's MiniGrid rows (tables 13, 19; table 17's -nolatent row repeats -mean's digit
for digit, so it is the same list)."""
PAPER_RETURNS["LaP3-nolatent"] = PAPER_RETURNS["LaP3-mean"]


def _register(name: str, description: str, rows: Sequence[Row], table: int | None,
              trials: int = MINIGRID_TRIALS, **grid: Any) -> None:
    """A return-first planning experiment; ``table``: the appendix table its references are from."""
    refs = {r[0]: PAPER_RETURNS[r[0]] for r in rows if table is not None and r[0] in PAPER_RETURNS}
    register_experiment(Experiment(
        name=name, description=description, settings=minigrid_grid(rows, **grid), trials=trials,
        reference=_refs(refs), source=_SOURCE.format(table) if table is not None else "",
        kind="plan", primary="return"))


_register("minigrid", "MiniGrid planning over action logits: LaP3 vs CEM, CMA-ES, RS (mean return, "
          "2000 rollouts)", [LAP3_ROW, *BASELINE_ROWS], table=13, trials=64)
_register("table13", "MiniGrid: max vs mean UCB, appendix table 13 (mean return)",
          [MEAN_ROW, LAP3_ROW], table=13)
_register("table17", "MiniGrid: partition latent vs none, appendix table 17 (mean return)",
          [NOLATENT_ROW, LAP3_ROW], table=17)
_register("table19", "MiniGrid: sampling latent Φh (CMA-ES in a RealNVP flow's latent), appendix "
          "table 19 (mean return)", [PHIH_ROW, LAP3_ROW], table=19)
_register("minigrid-small", "MiniGrid with 100 rollouts on DoorKey-6x6 and MultiRoom-N4-S5, 2 trials "
          "(a quick demo)", [LAP3_ROW, *BASELINE_ROWS], table=None, trials=2, budget=100,
          tasks=("DoorKey-6x6", "MultiRoom-N4-S5"))
