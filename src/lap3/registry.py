"""Optimisers by name: the built-in methods, listed explicitly, and :func:`register` for others.

Each built-in name maps to the module and class that implement it; the module is imported when
the method is first asked for, so a name never depends on what happens to be imported already,
and this module imports no optimiser (no import cycle with :mod:`lap3.base`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from lap3._lazy import resolve

if TYPE_CHECKING:
    from lap3.base import Optimizer
    from lap3.space import Space

_BUILTIN: dict[str, str] = {
    "cem": "lap3.optimizers.cem:CEM",
    "cmaes": "lap3.optimizers.cmaes:CMAES",
    "icem": "lap3.optimizers.icem:ICEM",
    "lamcts": "lap3.optimizers.lamcts:LaMCTS",
    "lap3": "lap3.optimizers.lap3:LaP3",
    "mppi": "lap3.optimizers.mppi:MPPI",
    "nevergrad": "lap3.optimizers.nevergrad_opt:Nevergrad",
    "opentuner": "lap3.optimizers.opentuner_opt:OpenTuner",
    "random": "lap3.optimizers.random_search:RandomSearch",
    "randdoot": "lap3.optimizers.voot:RandDOOT",
    "voo": "lap3.optimizers.voo:VOO",
    "voot": "lap3.optimizers.voot:VOOT",
}
_REGISTRY: dict[str, type[Optimizer]] = {}


def _key(method: str) -> str:
    return method.lower().replace("_", "-")


def register(klass: type[Optimizer]) -> type[Optimizer]:
    """Class decorator: make an optimiser available by its ``name``."""
    name = getattr(klass, "name", "")
    if not isinstance(name, str) or not name or name != _key(name):
        raise ValueError(f"register: optimiser name {name!r} must be lower-case, '-' not '_'")
    _REGISTRY[name] = klass
    return klass


def get_optimizer_class(method: str) -> type[Optimizer]:
    """The class registered under ``method``, with a clear error for unknown names."""
    if not isinstance(method, str):
        raise TypeError(f"method: expected a method name (str), got {type(method).__name__}; "
                        f"choose from {', '.join(available_methods())}")
    key = _key(method)
    if key in _REGISTRY:
        return _REGISTRY[key]
    if key not in _BUILTIN:
        choices = ", ".join(available_methods())
        raise ValueError(f"method: unknown optimiser {method!r}; choose from {choices}")
    klass: type[Optimizer] = resolve(_BUILTIN[key])
    _REGISTRY[key] = klass
    return klass


def with_budget_hint(method: str, options: dict[str, Any], budget: int) -> dict[str, Any]:
    """``options`` plus ``budget_hint=budget`` for a method whose ``Config`` has that field and
    where it is not set: methods that choose their strategy by the budget (nevergrad's NGOpt)
    are told the caller's (:func:`lap3.minimize`, the planner)."""
    import dataclasses

    config = getattr(get_optimizer_class(method), "Config", None)
    if (dataclasses.is_dataclass(config) and options.get("budget_hint") is None
            and any(f.name == "budget_hint" for f in dataclasses.fields(config))):
        return {**options, "budget_hint": int(budget)}
    return options


def available_methods() -> list[str]:
    """Names of all registered optimisers."""
    return sorted(set(_BUILTIN) | set(_REGISTRY))


def make_optimizer(method: str, space: Space, seed: int | None = None, *, preset: str | None = None,
                   family: str = "synthetic", task: str | None = None, budget: int | None = None,
                   **options: Any) -> Optimizer:
    """Create a registered optimiser by name, e.g. ``make_optimizer("lap3", space, seed=0)``.

    Args:
        method: A name from :func:`available_methods`.
        space: The search space.
        seed: Seed of the optimiser's random streams.
        preset: ``"paper"`` or ``"recommended"`` (:mod:`lap3.optimizers.presets`) for the task
            ``family`` (and ``task``, and the ``budget`` it will get); ``options`` override the
            preset's.
        **options: Fields of the method's ``Config``.
    """
    klass = get_optimizer_class(method)
    if preset is not None:
        from lap3.optimizers.presets import preset as named_preset

        options = {**named_preset(preset, klass.name, family, task, budget).method, **options}
    return klass(space, seed=seed, **options)
