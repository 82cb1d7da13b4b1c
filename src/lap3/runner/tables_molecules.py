"""The molecule experiments (docs/tasks.md §11; appendix tables 9, 15, 20), ``lap3 bench NAME``.

A trial runs one method for the objective's budget (1000 queries for QED, 4000 for the others;
appendix H.3) in the 32-d latent of lap3's shipped SELFIES VAE, or over SELFIES strings (table
20), and keeps the best molecule; the table reports the mean best score. Each trial also stores
its five best molecules, which ``lap3 report --plots`` draws. Registering these needs no RDKit or
weights: both are checked when a trial builds its task.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from lap3.optimizers.presets import preset
from lap3.runner.experiments import Experiment, Reference, Setting, register_experiment
from lap3.tasks.molecules import BUDGETS, OTHER_BUDGET, PREFIX

MOLECULE_OBJECTIVES = ("qed", "plogp", "osimertinib_mpo", "fexofenadine_mpo", "ranolazine_mpo",
                       "perindopril_mpo", "amlodipine_mpo", "sitagliptin_mpo", "zaleplon_mpo")
"""The columns (:data:`lap3.molecules.objectives.OBJECTIVES`, written out so that registering
the tables needs no RDKit): QED (as the paper), penalised logP, and seven GuacaMol MPOs in place of the
paper's DRD2, HIV and SARS, whose oracles need model files (docs/tasks.md §11)."""
MOLECULE_TRIALS = 16

Row = tuple[str, str, Mapping[str, Any], Mapping[str, Any], str]
"""``(row label, method, options, task kwargs, space suffix)``."""


def _row(label: str, method: str, suffix: str = "", task: Mapping[str, Any] | None = None,
         name: str = "paper", **extra: Any) -> Row:
    p = preset(name, method, "molecules")
    return (label, method, {**p.method, **p.planner, **extra}, {**p.task, **(task or {})}, suffix)


def molecule_grid(rows: Sequence[Row], objectives: Sequence[str] = MOLECULE_OBJECTIVES,
                  budget: int | None = None) -> tuple[Setting, ...]:
    """Settings of a molecule table: one per (row, objective); budget None: the paper's."""
    return tuple(Setting(f"{PREFIX}{o}{suffix}", tuple(kw.items()), method, tuple(opts.items()),
                         budget or BUDGETS.get(o, OTHER_BUDGET), row, o)
                 for row, method, opts, kw, suffix in rows for o in objectives)


LAP3_ROW = _row("LaP3", "lap3")
LAP3_RECOMMENDED_ROW = _row("LaP3 (recommended)", "lap3", name="recommended")
"""lap3's own preset beside the paper's (one persistent CMA-ES run with restarts placed by the
tree, 20 candidates per ask; :data:`lap3.optimizers.presets.RECOMMENDED_MOLECULE_LAP3`)."""
BASELINE_ROWS = (_row("RS", "random"), _row("CEM", "cem"), _row("CMA-ES", "cmaes"),
                 _row("LaMCTS", "lamcts"), _row("NGOpt", "nevergrad"))
PAPER_QED = (Reference("LaP3", "qed", 0.916),)
"""The paper's LaP3 best QED (table 9, hgraph2graph's latent: comparable in kind only)."""


def _register(name: str, description: str, rows: Sequence[Row], table: int | None,
              trials: int = MOLECULE_TRIALS, **grid: Any) -> None:
    register_experiment(Experiment(
        name=name, description=description, settings=molecule_grid(rows, **grid), trials=trials,
        reference=PAPER_QED if table == 9 else (),
        source=f"appendix, table {table}: best score" if table else "", kind="plan",
        primary="return"))


_register("table9", "Molecular design in a VAE latent, appendix table 9 (best score per run)",
          [*BASELINE_ROWS, LAP3_ROW, LAP3_RECOMMENDED_ROW], table=9)
_register("table15", "Molecular design: max vs mean UCB, appendix table 15 (best score)",
          [_row("LaP3-mean", "lap3", node_value="mean"), LAP3_ROW], table=15)
_register("table20", "Molecular design with vs without the learned latent (SELFIES strings), "
          "appendix table 20 (best score)",
          [_row("LaP3 (strings)", "lap3", suffix="-strings"), LAP3_ROW], table=20)
_register("molecules-small", "QED with 100 queries, 2 trials (a quick demo)",
          [_row("RS", "random"), LAP3_ROW], table=None, trials=2, budget=100, objectives=("qed",))
