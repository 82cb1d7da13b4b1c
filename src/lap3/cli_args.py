"""Argument types, ``-o KEY=VALUE`` option parsing and output-path checks of the ``lap3``
command line (:mod:`lap3.cli`)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import tempfile
import types
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from lap3.registry import get_optimizer_class


class UsageError(Exception):
    """A mistake in the command line; printed as one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1 or str(n) != text.strip().lstrip("+"):
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return n


def size_arg(text: str) -> int:
    """A positive integer of at most :data:`MAX_SIZE` (a dimension, a batch)."""
    n = positive_int(text)
    if n > MAX_SIZE:
        raise argparse.ArgumentTypeError(f"expected at most {MAX_SIZE}, got {text!r}")
    return n


def nonnegative_int(text: str) -> int:
    if not text.strip().isdigit():
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return int(text)


def name_list(text: str) -> list[str]:
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"expected comma-separated names, got {text!r}")
    return names


_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def parse_option(text: str) -> tuple[str, Any]:
    """``key=value`` with the value read as a JSON literal when possible (``cp=1.5``,
    ``use_x=true``, ``sizes=[1,2]``), else kept as a string (``kernel=rbf``)."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not _KEY.match(key):
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE (e.g. cp=1.5), got {text!r}")
    try:
        value: Any = json.loads(raw)
    except ValueError:
        value = raw
    return key, value


def options_dict(pairs: Sequence[tuple[str, Any]] | None) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs or ():
        if k in out:
            raise UsageError(f"argument -o/--option: {k!r} given twice")
        out[k] = v
    return out


# -- checks made before any work -------------------------------------------------------------
MAX_SIZE = 10**6
"""Largest value an integer ``-o`` option may take (populations, sample caps, network sizes)."""

POPULATION_OPTIONS = ("popsize", "min_popsize", "n_init")
"""Integer options that size a batch of evaluations: at most the ``--budget``."""

_TYPE_NAMES: dict[type, str] = {bool: "true or false", int: "an integer", float: "a number",
                                str: "a string"}


def _field_kinds(config: Any) -> dict[str, tuple[type, bool]]:
    """Field name -> (bool, int, float or str; whether None is allowed) of a Config dataclass,
    from its annotations; fields of other types are left out (not checked here)."""
    if not dataclasses.is_dataclass(config):
        return {}
    try:
        hints = typing.get_type_hints(config)
    except Exception:  # unresolvable annotations: the Config checks its values itself
        return {}
    out = {}
    for f in dataclasses.fields(config):
        hint = hints.get(f.name)
        union = isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union
        members = typing.get_args(hint) if union else (hint,)
        base = [m for m in members if m is not type(None)]
        if len(base) == 1 and base[0] in _TYPE_NAMES:
            out[f.name] = (base[0], len(base) < len(members))
    return out


def _shown(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value)


def _typed_value(key: str, value: Any, kind: tuple[type, bool], method: str,
                 budget: int | None) -> Any:
    base, nullable = kind
    expected = _TYPE_NAMES[base] + (" or null" if nullable else "")
    given = _shown(value)

    def refuse(detail: str = "") -> NoReturn:
        raise UsageError(f"-o {key}={given}: method {method} expects {expected} for "
                         f"{key}{detail}")

    if value is None:
        return None if nullable else refuse()
    if base is str:
        return value if isinstance(value, str) else _shown(value)
    if isinstance(value, bool) != (base is bool):
        refuse()
    if base is bool:
        return value
    if base is float:
        if isinstance(value, int | float):
            return float(value)
        try:
            return float(value)  # inf, nan (the Config says whether they are allowed)
        except (TypeError, ValueError):
            refuse()
    if isinstance(value, float) and value.is_integer():
        value = int(value)  # 1e3
    if not isinstance(value, int):
        refuse()
    if abs(value) > MAX_SIZE:
        refuse(f" of at most {MAX_SIZE}")
    if key in POPULATION_OPTIONS and budget is not None and value > budget:
        refuse(f" of at most the budget ({budget} evaluations, --budget)")
    return value


def typed_options(method: str, pairs: Sequence[tuple[str, Any]] | None,
                  budget: int | None = None) -> list[tuple[str, Any]]:
    """The ``-o KEY=VALUE`` pairs checked and converted against the field types of
    ``method``'s ``Config`` (an int field takes integers up to :data:`MAX_SIZE`, a float field
    numbers, a bool field true/false, ``null`` where the default may be None; the
    :data:`POPULATION_OPTIONS` at most ``budget``). Keys that are not Config fields (planner
    options, typos) pass unchanged, to be checked where they are used.

    Raises:
        UsageError: naming the option, the expected type and the method.
    """
    if not pairs:
        return []
    try:
        klass = get_optimizer_class(method)
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    kinds = _field_kinds(getattr(klass, "Config", None))
    return [(k, _typed_value(k, v, kinds[k], klass.name, budget) if k in kinds else v)
            for k, v in pairs]


PICTURE_SUFFIXES = ("eps", "jpeg", "jpg", "pdf", "png", "ps", "svg", "svgz", "tif", "tiff",
                    "webp")
"""File types a picture (``--out`` of ``lap3 plan``) may be written as (matplotlib's)."""


def check_output(flag: str, path: str | os.PathLike[str] | None, *, directory: bool = False,
                 beside: bool = False, picture: bool = False) -> None:
    """Refuse, before any work starts, an output path that cannot be written.

    A missing folder is fine when it can be made (the writers make it): the nearest existing
    one must then be writable. Writability is tried by creating an unnamed temporary file
    there (so it also holds for root and for read-only file systems).

    Args:
        flag: The option, for the message (e.g. ``"--out"``).
        path: The file (``directory=True``: the folder) to be written; None: nothing to check.
        directory: ``path`` is a folder that files are written into.
        beside: Also the folder of an existing file must be writable (SQLite writes its
            journal beside the database).
        picture: ``path`` is a picture: its suffix, if any, must be a known image type.

    Raises:
        UsageError: ``"--out: cannot write PATH: why"``.
    """
    if path is None:
        return
    text = os.fspath(path)

    def refuse(why: str) -> NoReturn:
        raise UsageError(f"{flag}: cannot write {text}: {why}")

    if not text.strip():
        raise UsageError(f"{flag}: empty path")
    target = Path(text)
    suffix = target.suffix.lower().lstrip(".")
    if picture and suffix and suffix not in PICTURE_SUFFIXES:
        refuse(f"unknown picture type .{suffix} (use one of {', '.join(PICTURE_SUFFIXES)})")
    if target.exists():
        if directory != target.is_dir():
            refuse("not a directory" if directory else "it is a directory")
        if not directory and not os.access(target, os.W_OK):
            refuse("permission denied")
        if not (directory or beside):
            return
        folder = target if directory else target.parent
    else:
        folder = target.parent
        while not folder.exists() and folder != folder.parent:
            folder = folder.parent
        if not folder.is_dir():
            refuse(f"{folder} is not a directory")
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        refuse(f"directory {folder} is not writable ({exc.strerror or exc})")
