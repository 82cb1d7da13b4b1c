"""The MiniGrid experiments (SPEC 2.2; appendix tables 13, 17, 19), ``lap3 bench NAME``.

Trial i plans environment seed i open-loop over the logits of every step with 2000 rollouts and
executes the best plan; the tables report the mean return (the paper's metric) with the success
rate beside it. Importing :mod:`lap3.runner` registers them and the ``minigrid`` task family (its
tasks list as unavailable until the ``minigrid`` extra is installed).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from lap3.runner.experiments import Experiment, Reference, Setting, register_experiment, register_task_family
from lap3.tasks.minigrid import ABLATIONS, make_minigrid_task, method_preset, minigrid_task_names

MINIGRID_TASKS = ("DoorKey-6x6", "DoorKey-8x8", "KeyCorridorS3R3", "KeyCorridorS3R4",
                  "MultiRoom-N4-S5", "MultiRoom-N6")
MINIGRID_BUDGET = 2000
MINIGRID_TRIALS = 256  # the paper's; `--trials 64` for the benchmark's estimate
_SOURCE = "appendix, table {}: mean return over 256 trials"

register_task_family("minigrid", minigrid_task_names, make_minigrid_task, seeded=True)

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

_LAP3 = [(0.95, 0.03), (0.46, 0.13), (-2.27, 0.09), (-4.37, 0.13), (-11.68, 0.75), (-113.53, 4.49)]
_MEAN = [(0.98, 0.02), (0.25, 0.13), (-2.36, 0.09), (-4.36, 0.12), (-11.78, 0.77), (-114.63, 4.53)]
_PHIH = [(0.97, 0.02), (0.48, 0.11), (-2.19, 0.15), (-4.22, 0.13), (-10.68, 0.68), (-112.72, 4.46)]

register_experiment(Experiment(
    name="minigrid",
    description="MiniGrid planning over action logits: LaP3 vs CEM, CMA-ES, RS (mean return, 2000 rollouts)",
    settings=minigrid_grid([LAP3_ROW, *BASELINE_ROWS]),
    trials=64,
    reference=_refs({"LaP3": _LAP3}),
    source=_SOURCE.format(13),
    kind="plan",
    primary="return",
))

register_experiment(Experiment(
    name="table13",
    description="MiniGrid: max vs mean UCB, appendix table 13 (mean return)",
    settings=minigrid_grid([MEAN_ROW, LAP3_ROW]),
    trials=MINIGRID_TRIALS,
    reference=_refs({"LaP3-mean": _MEAN, "LaP3": _LAP3}),
    source=_SOURCE.format(13),
    kind="plan",
    primary="return",
))

register_experiment(Experiment(
    name="table17",
    description="MiniGrid: partition latent vs none, appendix table 17 (mean return)",
    settings=minigrid_grid([NOLATENT_ROW, LAP3_ROW]),
    trials=MINIGRID_TRIALS,
    # the paper's -nolatent row repeats table 13's -mean row digit for digit
    reference=_refs({"LaP3-nolatent": _MEAN, "LaP3": _LAP3}),
    source=_SOURCE.format(17),
    kind="plan",
    primary="return",
))

register_experiment(Experiment(
    name="table19",
    description="MiniGrid: sampling latent Φh (CMA-ES in a RealNVP flow's latent), appendix table 19 "
                "(mean return)",
    settings=minigrid_grid([PHIH_ROW, LAP3_ROW]),
    trials=MINIGRID_TRIALS,
    reference=_refs({"LaP3-latent Φh": _PHIH, "LaP3": _LAP3}),
    source=_SOURCE.format(19),
    kind="plan",
    primary="return",
))

register_experiment(Experiment(
    name="minigrid-small",
    description="MiniGrid with 100 rollouts on DoorKey-6x6 and MultiRoom-N4-S5, 2 trials (a quick demo)",
    settings=minigrid_grid([LAP3_ROW, *BASELINE_ROWS], budget=100,
                           tasks=("DoorKey-6x6", "MultiRoom-N4-S5")),
    trials=2,
    kind="plan",
    primary="return",
))
