"""One task factory for every family: :func:`make_task` by name, and the families by name.

The built-in families are listed here explicitly; each family's module is imported only when
one of its tasks is built or listed, so a missing optional extra (``minigrid``) affects only its
own family. A family is ``names()`` (may raise ImportError naming the missing extra) and
``make(name, **kwargs)``; a *seeded* family builds the episode of environment seed ``seed``
(planning: trial i plans environment seed i). Adding a task family is one module plus one entry
(or a call to :func:`register_task_family`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from lap3._checks import did_you_mean
from lap3._lazy import resolve
from lap3.tasks.base import PlanningTask, Task


@dataclass(frozen=True)
class TaskFamily:
    """A source of tasks (see the module docstring).

    Attributes:
        names: Lists the family's task names (ImportError when its extra is missing).
        make: ``make(name, **kwargs)`` (with ``seed=`` for a seeded family); a module-level
            function, so that worker processes can import it.
        seeded: Whether tasks are episodes of an environment seed.
        extra: The ``pip install lap3[extra]`` that the family needs, if any.
    """

    names: Callable[[], list[str]]
    make: Callable[..., Any]
    seeded: bool = False
    extra: str | None = None


def _lazy(target: str) -> Callable[..., Any]:
    """``module:attr[.attr]``, imported when first called."""
    mod, attr = target.split(":")

    def call(*args: Any, **kwargs: Any) -> Any:
        return resolve(target)(*args, **kwargs)

    call.__qualname__ = call.__name__ = attr
    call.__module__ = mod
    return call


TASK_FAMILIES: dict[str, TaskFamily] = {
    "synthetic": TaskFamily(_lazy("lap3.tasks.synthetic:available_tasks"),
                            _lazy("lap3.tasks.synthetic:SyntheticTask.named")),
    "nav": TaskFamily(_lazy("lap3.tasks.nav:nav_task_names"), _lazy("lap3.tasks.nav:NavObjective"),
                      seeded=True),
    "nav-policy": TaskFamily(_lazy("lap3.tasks.nav_policy:policy_task_names"),
                             _lazy("lap3.tasks.nav_policy:PolicySearchTask.from_name"), seeded=True),
    "minigrid": TaskFamily(_lazy("lap3.tasks.minigrid:minigrid_task_names"),
                           _lazy("lap3.tasks.minigrid:MiniGridObjective"), seeded=True,
                           extra="minigrid"),
    "compiler": TaskFamily(_lazy("lap3.tasks.compiler:compiler_task_names"),
                           _lazy("lap3.tasks.compiler:make_compiler_task")),
    "molecules": TaskFamily(_lazy("lap3.tasks.molecules:molecule_task_names"),
                            _lazy("lap3.tasks.molecules:make_molecule_task"), extra="molecules"),
    "control": TaskFamily(_lazy("lap3.tasks.control:control_task_names"),
                          _lazy("lap3.tasks.control:ControlTask"), seeded=True, extra="mujoco"),
    "pets": TaskFamily(_lazy("lap3.tasks.pets:pets_task_names"), _lazy("lap3.tasks.pets:PETSTask"),
                       seeded=True, extra="mujoco"),
    "pets-nav": TaskFamily(_lazy("lap3.tasks.pets_nav:pets_nav_task_names"),
                           _lazy("lap3.tasks.pets_nav:PETSNavTask"), seeded=True, extra="torch"),
}


def register_task_family(name: str, names: Callable[[], list[str]], make: Callable[..., Any], *,
                         seeded: bool = False, extra: str | None = None) -> None:
    """Make the tasks of a family available to :func:`make_task` and the experiments.

    ``make`` must be a module-level function: worker processes re-import its module. With
    ``seeded=True`` it is called with the trial's seed as ``seed=`` (an environment seed).
    """
    TASK_FAMILIES[name] = TaskFamily(names, make, seeded, extra)


_EXTRA_OF_MODULE: dict[str, str] = {
    "minigrid": "minigrid",
    "gymnasium": "minigrid",
    "matplotlib": "plots",
    "torch": "torch",
    "rdkit": "molecules",
    "selfies": "molecules",
    "stable_baselines3": "rl",
    "mujoco": "mujoco",
    "dask": "dask",
    "distributed": "dask",
}
"""Top-level third-party modules of lap3's extras, and the extra that installs each."""


def missing_extra(exc: ImportError) -> str | None:
    """The extra to install when ``exc`` is a missing optional third-party module, else None.

    ``exc``, or an ImportError it was raised ``from`` (lap3's install-hint wrappers), must be a
    ModuleNotFoundError of a module in :data:`_EXTRA_OF_MODULE`. A missing or broken lap3
    module, a missing core dependency or an incompatible extra gives None: not to be swallowed.
    """
    err: BaseException | None = exc
    while isinstance(err, ImportError):
        if isinstance(err, ModuleNotFoundError):
            return _EXTRA_OF_MODULE.get((err.name or "").partition(".")[0])
        err = err.__cause__
    return None


def _family_names(fam: TaskFamily) -> list[str]:
    try:
        return list(fam.names())
    except ImportError as exc:
        if missing_extra(exc) is None:
            raise
        return []  # the family's optional extra is missing


def available_tasks() -> dict[str, list[str]]:
    """Task names by family, e.g. ``{"synthetic": ["ackley", ...], ...}`` (a family whose
    optional extra is missing lists none)."""
    return {f: sorted(_family_names(fam)) for f, fam in TASK_FAMILIES.items()}


def task_family_name(task_name: str) -> str:
    """The name of the family that provides ``task_name``.

    Raises:
        ValueError: for an unknown task, listing the known ones and the missing extras.
    """
    if not isinstance(task_name, str):
        raise TypeError(f"task: expected a task name (str), got {type(task_name).__name__}")
    missing = []
    for fname, fam in TASK_FAMILIES.items():
        try:
            if task_name in fam.names():
                return fname
        except ImportError as exc:
            extra = missing_extra(exc)
            if extra is None:
                raise
            missing.append(f"{fname} (pip install lap3[{extra}])")
    known = sorted(n for names in available_tasks().values() for n in names)
    note = f"; unavailable task families: {', '.join(missing)}" if missing else ""
    hint = did_you_mean(task_name, known)
    raise ValueError(f"task: unknown task {task_name!r}{hint}; choose from "
                     f"{', '.join(known) or '(none)'}{note}")


def task_family(task_name: str) -> TaskFamily:
    """The family that provides ``task_name`` (see :func:`task_family_name`)."""
    return TASK_FAMILIES[task_family_name(task_name)]


def make_task(name: str, seed: int | None = None, **kwargs: Any) -> Task | PlanningTask:
    """Build any task by name: ``make_task("ackley", dim=20)``, ``make_task("MazeS3", seed=3)``.

    Args:
        name: A task of any family (``lap3 list`` shows them).
        seed: The environment seed of a planning episode (default 0); objective tasks ignore it.
        **kwargs: The family's task options (synthetic: ``dim``; navigation: ``latent``,
            ``success``; MiniGrid: ``latent``; policy search: ``features``).

    Raises:
        ValueError: for an unknown task or bad task options.
    """
    fam = task_family(name)
    if fam.seeded:
        kwargs = {**kwargs, "seed": 0 if seed is None else int(seed)}
    try:
        task: Task | PlanningTask = fam.make(name, **kwargs)
    except TypeError as exc:
        raise ValueError(f"task {name!r}: bad options {kwargs}: {exc}") from exc
    return task
