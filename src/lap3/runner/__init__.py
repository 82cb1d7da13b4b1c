"""The experiment runner: registered experiments, a SQLite results store, a parallel executor,
and the paper-style report (``lap3 bench``, ``lap3 report``).

Example::

    from lap3.runner import ResultStore, get_experiment, run_experiment, format_table

    exp = get_experiment("synthetic-small").select(methods=["random"])
    with ResultStore("results.sqlite") as store:
        run_experiment(exp, store, workers=2)
        print(format_table(exp, store))
"""

from lap3.runner.execute import Failure, Job, RunSummary, TrialOutcome, run_experiment, run_trial
from lap3.runner.experiments import (
    Experiment,
    Reference,
    Setting,
    available_experiments,
    get_experiment,
    register_experiment,
)
from lap3.runner.insight import write_insight
from lap3.runner.report import (
    MissingDependencyError,
    format_table,
    summarize,
    write_csv,
    write_plots,
)
from lap3.runner.rerun import Rerun, rerun_trial
from lap3.runner.store import DEFAULT_DB, ResultStore, TrialRecord
from lap3.runner.tables import nav_grid  # registers the paper's tables and the nav tasks
from lap3.runner.tables_compiler import compiler_grid  # registers the compiler tables
from lap3.runner.tables_control import control_grid  # registers the control tables (table 3)
from lap3.runner.tables_minigrid import minigrid_grid  # registers the MiniGrid tables and tasks
from lap3.runner.tables_molecules import molecule_grid  # registers the molecule tables
from lap3.tasks.registry import available_tasks, register_task_family

__all__ = [
    "DEFAULT_DB",
    "Experiment",
    "Failure",
    "Job",
    "MissingDependencyError",
    "Reference",
    "Rerun",
    "ResultStore",
    "RunSummary",
    "Setting",
    "TrialOutcome",
    "TrialRecord",
    "available_experiments",
    "available_tasks",
    "compiler_grid",
    "control_grid",
    "format_table",
    "get_experiment",
    "minigrid_grid",
    "molecule_grid",
    "nav_grid",
    "register_experiment",
    "register_task_family",
    "rerun_trial",
    "run_experiment",
    "run_trial",
    "summarize",
    "write_insight",
    "write_csv",
    "write_plots",
]
