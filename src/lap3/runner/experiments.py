"""Registered experiments (one per appendix table) and the task factory they draw on.

An :class:`Experiment` is a grid of :class:`Setting` s (task x method x budget), each run for a
number of seeded trials by :mod:`lap3.runner.execute` and printed by :mod:`lap3.runner.report`
as the paper's table: one row per method, one column per task.

Tasks are built by :func:`lap3.tasks.make_task` (the task families of
:mod:`lap3.tasks.registry`), so a new family plugs in without touching the runner. A *seeded*
family builds one task instance per trial seed (planning: trial i is environment seed i); an
experiment of ``kind="plan"`` reports success rates and returns.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

OptionItems = tuple[tuple[str, Any], ...]


def _freeze(items: Mapping[str, Any] | Iterable[tuple[str, Any]] | None, what: str) -> OptionItems:
    """Sorted ``((key, value), ...)`` of JSON-serialisable values (a hashable mapping)."""
    pairs = dict(items or {})
    for k, v in pairs.items():
        if not isinstance(k, str):
            raise TypeError(f"{what}: keys must be strings, got {k!r}")
        try:
            json.dumps(v)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"{what}: value of {k!r} is not JSON-serialisable: {v!r}") from exc
    return tuple(sorted((k, _hashable(v)) for k, v in pairs.items()))


def _hashable(v: Any) -> Any:
    """Lists become tuples so a setting can be hashed (JSON writes both as arrays)."""
    if isinstance(v, list | tuple):
        return tuple(_hashable(x) for x in v)
    if isinstance(v, dict):
        raise TypeError(f"options: nested mappings are not supported, got {v!r}")
    return v


@dataclass(frozen=True)
class Setting:
    """One cell of an experiment's table: a method with a budget on a task.

    Attributes:
        task: Task name, resolved by :func:`lap3.tasks.make_task` (e.g. ``"ackley"``).
        task_kwargs: Arguments of the task factory, e.g. ``(("dim", 20),)``.
        method: Registered optimiser name (see :func:`lap3.available_methods`).
        options: Method options as sorted ``(key, value)`` pairs (JSON values).
        budget: Evaluations per trial.
        row: Table row label (the method as the paper names it, e.g. ``"LaP3"``).
        column: Table column label (the task, e.g. ``"Ackley-20D"``).
    """

    task: str
    task_kwargs: OptionItems
    method: str
    options: OptionItems
    budget: int
    row: str
    column: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "task_kwargs", _freeze(self.task_kwargs, "task_kwargs"))
        object.__setattr__(self, "options", _freeze(self.options, "options"))
        if isinstance(self.budget, bool) or not isinstance(self.budget, int) or self.budget < 1:
            raise ValueError(f"budget: expected a positive integer, got {self.budget!r}")

    @property
    def config(self) -> dict[str, Any]:
        """JSON-safe description of what is run (everything but the labels and the seed)."""
        return {
            "task": self.task,
            "task_kwargs": dict(self.task_kwargs),
            "method": self.method,
            "options": dict(self.options),
            "budget": self.budget,
        }

    @property
    def key(self) -> str:
        """Stable identity of the setting in the results store (canonical JSON of
        :attr:`config`): relabelling a row keeps its results, changing an option does not."""
        return json.dumps(self.config, sort_keys=True, separators=(",", ":"))


@dataclass(frozen=True)
class Reference:
    """A value reported in the paper for one table cell (mean ± standard error; NaN when the
    paper gives no error). Planning experiments give success percentages."""

    row: str
    column: str
    mean: float
    se: float = math.nan


@dataclass(frozen=True)
class Experiment:
    """A registered experiment: settings x seeded trials, printed as one table.

    Attributes:
        name: Registry name (``lap3 bench NAME``).
        description: One line for ``lap3 list``.
        settings: The table cells, in row-major display order.
        trials: Default number of seeded trials per setting (seeds 0..trials-1).
        reference: The paper's values, printed beside ours. Rows with a reference but no
            setting (methods lap3 does not have) are shown with the paper's values only.
        source: Where the reference values come from (e.g. ``"appendix, table 4"``).
        kind: ``"optimize"`` (tables of final regret or value) or ``"plan"`` (trials are
            planning episodes; tables of success % and return).
        primary: For ``"plan"``: the metric shown first and compared with ``reference``,
            ``"success"`` (%) or ``"return"`` (the MiniGrid tables report mean returns).
    """

    name: str
    description: str
    settings: tuple[Setting, ...]
    trials: int = 10
    reference: tuple[Reference, ...] = field(default=())
    source: str = ""
    kind: str = "optimize"
    primary: str = "success"

    def __post_init__(self) -> None:
        object.__setattr__(self, "settings", tuple(self.settings))
        object.__setattr__(self, "reference", tuple(self.reference))
        keys = [(s.row, s.column) for s in self.settings]
        if len(set(keys)) != len(keys):
            raise ValueError(f"experiment {self.name!r}: two settings share a (row, column) cell")
        if len({s.key for s in self.settings}) != len(self.settings):
            raise ValueError(f"experiment {self.name!r}: two settings run the same configuration")
        if self.trials < 1:
            raise ValueError(f"trials: expected a positive integer, got {self.trials!r}")
        if self.kind not in ("optimize", "plan"):
            raise ValueError(f"kind: expected 'optimize' or 'plan', got {self.kind!r}")
        if self.primary not in ("success", "return"):
            raise ValueError(f"primary: expected 'success' or 'return', got {self.primary!r}")

    @property
    def rows(self) -> list[str]:
        """Row labels in display order."""
        return list(dict.fromkeys(s.row for s in self.settings))

    @property
    def display_rows(self) -> list[str]:
        """Rows of the printed table: :attr:`rows`, then rows known only from the paper."""
        rows = self.rows
        return rows + list(dict.fromkeys(r.row for r in self.reference if r.row not in rows))

    @property
    def columns(self) -> list[str]:
        """Column labels in display order."""
        return list(dict.fromkeys(s.column for s in self.settings))

    def setting(self, row: str, column: str) -> Setting | None:
        """The setting of a cell, or None when the cell is empty."""
        for s in self.settings:
            if s.row == row and s.column == column:
                return s
        return None

    def reference_for(self, row: str, column: str) -> Reference | None:
        """The paper's value for a cell, if recorded."""
        for r in self.reference:
            if r.row == row and r.column == column:
                return r
        return None

    def select(self, methods: Sequence[str] | None = None,
               tasks: Sequence[str] | None = None) -> Experiment:
        """A copy restricted to some methods and tasks.

        Args:
            methods: Method names or row labels (case-insensitive); None keeps all.
            tasks: Task names or column labels (case-insensitive); None keeps all.

        Raises:
            ValueError: naming a filter value that matches nothing, with the choices.
        """
        settings = list(self.settings)
        for what, wanted, fields in (("methods", methods, ("method", "row")),
                                     ("tasks", tasks, ("task", "column"))):
            if not wanted:
                continue
            names = {getattr(s, f).lower() for s in self.settings for f in fields}
            unknown = [w for w in wanted if w.lower() not in names]
            if unknown:
                choices = ", ".join(sorted({getattr(s, fields[0]) for s in self.settings}))
                raise ValueError(f"{what}: {', '.join(map(repr, unknown))} not in experiment "
                                 f"{self.name!r}; choose from {choices}")
            low = {w.lower() for w in wanted}
            settings = [s for s in settings if any(getattr(s, f).lower() in low for f in fields)]
        kept = {s.row for s in settings}
        ran = set(self.rows)  # references of deselected methods go; paper-only rows stay
        refs = tuple(r for r in self.reference if r.row in kept or r.row not in ran)
        return dataclasses.replace(self, settings=tuple(settings), reference=refs)


# -- task families ---------------------------------------------------------------------------
# -- experiment registry ---------------------------------------------------------------------
_EXPERIMENTS: dict[str, Experiment] = {}


def register_experiment(exp: Experiment, *, replace: bool = False) -> Experiment:
    """Add an experiment to the registry (``replace=True`` to redefine a name)."""
    if exp.name in _EXPERIMENTS and not replace:
        raise ValueError(f"experiment {exp.name!r} is already registered")
    _EXPERIMENTS[exp.name] = exp
    return exp


def get_experiment(name: str) -> Experiment:
    """A registered experiment by name.

    Raises:
        ValueError: for an unknown name, listing the choices.
    """
    if name not in _EXPERIMENTS:
        raise ValueError(f"experiment: unknown experiment {name!r}; choose from "
                         f"{', '.join(available_experiments())}")
    return _EXPERIMENTS[name]


def available_experiments() -> list[str]:
    """Names of all registered experiments."""
    return sorted(_EXPERIMENTS)


def grid(methods: Sequence[tuple[str, str, Mapping[str, Any]]],
         columns: Sequence[tuple[str, str, Mapping[str, Any], int]]) -> tuple[Setting, ...]:
    """Settings of a full table.

    Args:
        methods: ``(row label, method, options)`` per row.
        columns: ``(column label, task, task kwargs, budget)`` per column.
    """
    return tuple(
        Setting(task, tuple(kw.items()), method, tuple(opts.items()), budget, row, col)
        for row, method, opts in methods
        for col, task, kw, budget in columns
    )
