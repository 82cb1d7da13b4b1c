"""The registered experiments: one per appendix table (``lap3 bench NAME``).

Synthetic functions (appendix table 4) and the navigation planning tables (appendix tables 5, 7,
11, 12, 16; appendix H.1). Importing :mod:`lap3.runner` registers them; the navigation task family is
registered here too (its tasks list as unavailable until the simulator is importable).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from lap3.optimizers.presets import ACTION_CORR, lamcts_options, lap3_options, preset
from lap3.optimizers.presets import SIGMA_INIT as _SIGMA_INIT
from lap3.runner.experiments import Experiment, Reference, Setting, grid, register_experiment
from lap3.tasks.nav import NAV_TASKS

SIGMA_INIT = _SIGMA_INIT["nav"]
RECOMMENDED_LAP3 = lap3_options("recommended", "nav")


def paper_lap3(task: str) -> dict[str, Any]:
    """The paper's LaP3 on navigation task ``task`` (:mod:`lap3.optimizers.presets`), with its
    planner option: one candidate per selection (docs/protocol.md §5)."""
    p = preset("paper", "lap3", "nav", task)
    return {**p.method, **p.planner}


PAPER_LAP3_TASK = preset("paper", "lap3", "nav").task
"""Task options of the paper's LaP3 on navigation: the authors' CNN(|frames − batch mean|)."""
PAPER_RS = preset("paper", "random", "nav").method
"""The authors' random shooting: every action from N(0, 1) (docs/protocol.md §4)."""


def lamcts_preset(task: str) -> dict[str, Any]:
    """LaMCTS tuned like LaP3 on navigation task ``task`` (:mod:`lap3.optimizers.presets`)."""
    return lamcts_options("nav", task)

# Row labels as the paper writes them; rows in the paper's order.
PAPER_METHODS: tuple[tuple[str, str, Mapping[str, Any]], ...] = (
    ("LaP3", "lap3", {}),
    ("LaMCTS", "lamcts", {}),
    ("CMA-ES", "cmaes", {}),
    ("CEM", "cem", {}),
    ("RS", "random", {}),
    ("VOO", "voo", {}),
)


def _ref(row: str, columns: Sequence[str], values: Sequence[tuple[float, float]]
         ) -> list[Reference]:
    return [Reference(row, c, m, s) for c, (m, s) in zip(columns, values, strict=True)]


_T4_COLS = ("Ackley-20D", "Levy-20D", "Ackley-100D", "Levy-100D")

register_experiment(Experiment(
    name="synthetic",
    description="Synthetic functions, appendix table 4 (final regret, 10 trials)",
    settings=grid(PAPER_METHODS, [
        ("Ackley-20D", "ackley", {"dim": 20}, 1000),
        ("Levy-20D", "levy", {"dim": 20}, 1000),
        ("Ackley-100D", "ackley", {"dim": 100}, 10000),
        ("Levy-100D", "levy", {"dim": 100}, 10000),
        ("Rastrigin-20D", "rastrigin", {"dim": 20}, 1000),
        ("Rosenbrock-20D", "rosenbrock", {"dim": 20}, 1000),
    ]),
    trials=10,
    reference=tuple(
        _ref("LaMCTS", _T4_COLS, [(0.48, 0.03), (0.51, 0.09), (0.65, 0.25), (14.24, 4.87)])
        + _ref("LaP3", _T4_COLS, [(0.49, 0.04), (0.34, 0.07), (0.46, 0.15), (11.95, 3.56)])
    ),
    source="appendix, table 4",
))

register_experiment(Experiment(
    name="synthetic-small",
    description="Ackley and Levy in 10-D with 300 evaluations (a quick demo, 3 trials)",
    settings=grid(PAPER_METHODS, [
        ("Ackley-10D", "ackley", {"dim": 10}, 300),
        ("Levy-10D", "levy", {"dim": 10}, 300),
    ]),
    trials=3,
))


# -- navigation (appendix H.1): trial i = environment seed i, success % over trials ---------

NAV_BUDGET = 2000
NAV_TRIALS = 256  # the paper's; `lap3 bench table5 --trials 32` for a quicker estimate
_NAV_SOURCE = "appendix, table {}: success % over 256 trials"

OptionsFor = Callable[[str], Mapping[str, Any]]
"""Options of a row as a function of the task (Cp differs on SelectObj)."""
NavRow = tuple[str, str, OptionsFor, Mapping[str, Any]]
"""``(row label, method, options(task), task kwargs)``."""
NO_FEATURES = {"latent": "none"}
"""Task kwargs of methods that ignore features: skip rendering and the CNN."""


def _lap3(**over: Any) -> OptionsFor:
    return lambda task: {**paper_lap3(task), **over}


def _fixed(options: Mapping[str, Any]) -> OptionsFor:
    return lambda task: dict(options)


def nav_grid(rows: Sequence[NavRow],
             budget: int = NAV_BUDGET, tasks: Sequence[str] = NAV_TASKS) -> tuple[Setting, ...]:
    """Settings of a navigation table.

    Args:
        rows: ``(row label, method, options(task), task kwargs)`` per row.
        budget: Rollouts per trial.
        tasks: The columns.
    """
    return tuple(Setting(task, tuple(kw.items()), method, tuple(opts(task).items()), budget,
                         row, task)
                 for row, method, opts, kw in rows for task in tasks)


LAP3_ROW: NavRow = ("LaP3", "lap3", _lap3(), PAPER_LAP3_TASK)
BASELINE_ROWS: tuple[NavRow, ...] = (
    ("LaMCTS", "lamcts", lamcts_preset, NO_FEATURES),
    ("CMA-ES", "cmaes", _fixed({"sigma": SIGMA_INIT}), NO_FEATURES),
    ("CEM", "cem", _fixed({"sigma": SIGMA_INIT}), NO_FEATURES),
    ("RS", "random", _fixed(PAPER_RS), NO_FEATURES),
    ("VOOT", "voot", _fixed({}), NO_FEATURES),
    ("RandDOOT", "randdoot", _fixed({}), NO_FEATURES),
)
ABLATION_ROWS: dict[str, NavRow] = {
    "mean": ("LaP3-mean", "lap3", _lap3(node_value="mean"), PAPER_LAP3_TASK),
    "nolatent": ("LaP3-nolatent", "lap3", _lap3(latent="x"), NO_FEATURES),
    "notree": ("LaP3-notree", "lap3", _lap3(descend=False), PAPER_LAP3_TASK),
    "noUCB": ("LaP3-noUCB", "lap3", _lap3(cp=0.0), PAPER_LAP3_TASK),
}


def _nav_refs(table: Mapping[str, Sequence[tuple[float, float]]]) -> tuple[Reference, ...]:
    return tuple(ref for row, vals in table.items() for ref in _ref(row, NAV_TASKS, vals))


_LAP3_PAPER = [(57.0, 3.1), (89.1, 2.0), (45.3, 3.1)]
_CEM_PAPER = [(25.0, 2.7), (69.9, 2.9), (0.4, 0.4)]
_MEAN_PAPER = [(43.4, 3.1), (83.6, 2.3), (16.0, 2.3)]
_NOLATENT_PAPER = [(26.6, 2.8), (54.3, 3.1), (2.3, 0.9)]

register_experiment(Experiment(
    name="table5",
    description="Navigation (MiniWorld-style) planning, appendix table 5 (success %, 2000 rollouts)",
    settings=nav_grid([LAP3_ROW, *BASELINE_ROWS]),
    trials=NAV_TRIALS,
    reference=_nav_refs({
        "LaMCTS": [(23.4, 2.6), (20.3, 2.5), (0.8, 0.6)],
        "RS": [(0.4, 0.4), (0.0, 0.0), (3.1, 1.1)],
        "CMA-ES": [(23.8, 2.7), (79.7, 2.5), (1.2, 0.7)],
        "CEM": _CEM_PAPER,
        "VOOT": [(26.2, 2.7), (0.0, 0.0), (0.0, 0.0)],
        "RandDOOT": [(25.0, 2.7), (0.0, 0.0), (0.0, 0.0)],
        "iLQR": [(3.1, 1.1), (0.8, 0.6), (1.6, 0.8)],
        "PPO": [(0.0, 0.0), (0.0, 0.0), (31.3, 8.2)],
        "LaP3": _LAP3_PAPER,
    }),
    source=_NAV_SOURCE.format(5),
    kind="plan",
))

register_experiment(Experiment(
    name="table7",
    description="Navigation ablations of region selection, appendix table 7 (success %)",
    settings=nav_grid([LAP3_ROW, *ABLATION_ROWS.values()]),
    trials=NAV_TRIALS,
    reference=_nav_refs({
        "LaP3": _LAP3_PAPER,
        "LaP3-mean": _MEAN_PAPER,
        "LaP3-nolatent": _NOLATENT_PAPER,
        "LaP3-notree": [(24.6, 2.7), (0.0, 0.0), (2.7, 1.0)],
        "LaP3-noUCB": [(28.1, 2.8), (76.6, 2.6), (1.6, 0.8)],
    }),
    source=_NAV_SOURCE.format(7),
    kind="plan",
))

register_experiment(Experiment(
    name="table12",
    description="Navigation: max vs mean UCB, appendix table 12 (success %)",
    settings=nav_grid([ABLATION_ROWS["mean"], LAP3_ROW]),
    trials=NAV_TRIALS,
    reference=_nav_refs({"LaP3-mean": _MEAN_PAPER, "LaP3": _LAP3_PAPER}),
    source=_NAV_SOURCE.format(12),
    kind="plan",
))

register_experiment(Experiment(
    name="table16",
    description="Navigation: partition latent vs none, appendix table 16 (success %)",
    settings=nav_grid([ABLATION_ROWS["nolatent"], LAP3_ROW]),
    trials=NAV_TRIALS,
    reference=_nav_refs({"LaP3-nolatent": _NOLATENT_PAPER, "LaP3": _LAP3_PAPER}),
    source=_NAV_SOURCE.format(16),
    kind="plan",
))

register_experiment(Experiment(
    name="table11",
    description="Navigation: LaP3's sensitivity to Cp, appendix table 11 (success %)",
    settings=nav_grid([BASELINE_ROWS[2], *((f"LaP3 Cp={cp:g}", "lap3", _lap3(cp=cp), PAPER_LAP3_TASK)
                                          for cp in (1.0, 2.0, 4.0))]),
    trials=NAV_TRIALS,
    reference=_nav_refs({
        "CEM": _CEM_PAPER,
        "LaP3 Cp=1": [(52.7, 3.1), (89.5, 1.9), (6.6, 1.6)],
        "LaP3 Cp=2": [(57.0, 3.1), (89.1, 2.0), (23.1, 2.6)],
        "LaP3 Cp=4": [(53.5, 3.1), (87.1, 2.1), (45.3, 3.1)],
    }),
    source=_NAV_SOURCE.format(11),
    kind="plan",
))

register_experiment(Experiment(
    name="nav-tuning",
    description="Navigation: CEM/CMA-ES/RS sigma grid of appendix G and LaP3 paper vs recommended",
    settings=nav_grid([
        *((f"{label} sigma={s:g}", method, _fixed({"sigma": s}), NO_FEATURES)
          for label, method in (("CEM", "cem"), ("CMA-ES", "cmaes"), ("RS", "random"))
          for s in (1.0, 2.0, 4.0, 8.0)),
        LAP3_ROW,
        ("LaP3 (recommended)", "lap3", _fixed(RECOMMENDED_LAP3), {}),
    ]),
    trials=32,
    kind="plan",
))


register_experiment(Experiment(
    name="table10",
    description="Navigation in parameter space: LaMCTS over a linear policy on random-CNN features "
                "(LaMCTS-parameter), appendix table 10 (success %)",
    settings=tuple(Setting(f"{t}-policy", (("features", "cnn"),), "lamcts", tuple(lamcts_preset(t).items()),
                           NAV_BUDGET, "LaMCTS-parameter", t) for t in NAV_TASKS),
    trials=NAV_TRIALS,
    reference=_nav_refs({
        "LaMCTS-parameter": [(10.9, 1.9), (9.4, 1.8), (100.0, 0.0)],
        "PPO": [(0.0, 0.0), (0.0, 0.0), (31.3, 8.2)],
        "LaP3": _LAP3_PAPER,
    }),
    source=_NAV_SOURCE.format(10),
    kind="plan",
))

_CORR = {"action_corr": ACTION_CORR}

register_experiment(Experiment(
    name="nav-correlated",
    description=f"Navigation with AR(1)-correlated action coordinates (rho {ACTION_CORR:g}, the "
                "recommended planning preset) for LaP3 and the baselines (success %)",
    settings=nav_grid([
        ("LaP3 (recommended)", "lap3", _fixed({**RECOMMENDED_LAP3, **_CORR}), {}),
        ("CMA-ES", "cmaes", _fixed({"sigma": SIGMA_INIT, **_CORR}), NO_FEATURES),
        ("CEM", "cem", _fixed({"sigma": SIGMA_INIT, **_CORR}), NO_FEATURES),
        ("RS", "random", _fixed(_CORR), NO_FEATURES),
    ]),
    trials=64,
    kind="plan",
))

register_experiment(Experiment(
    name="nav-small",
    description="Navigation with 200 rollouts and 2 trials (a quick demo and test)",
    settings=nav_grid([LAP3_ROW, *BASELINE_ROWS], budget=200),
    trials=2,
    kind="plan",
))
