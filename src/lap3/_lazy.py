"""Resolve ``"module:attr[.attr]"`` names on first use: the registries of methods, latents and
task families list their built-ins this way, so nothing depends on import order."""

from __future__ import annotations

import importlib
from typing import Any


def resolve(target: str) -> Any:
    """Import ``module`` and return ``module.attr`` (dotted attributes allowed)."""
    mod, attr = target.split(":")
    obj: Any = importlib.import_module(mod)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj
