"""Argument checks shared by the public entry points (one wording for every error).

Integers accept Python and NumPy integers (never ``bool``), numbers accept any real scalar (never
``bool``, a string or a complex), booleans accept only ``True``/``False`` (and ``numpy.bool_``):
``1`` or ``"yes"`` for a flag is refused rather than guessed. Every error names the argument and
what was expected.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import numbers
import types
import typing
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def is_int(v: Any) -> bool:
    """Whether ``v`` is an integer (Python or NumPy), not a bool."""
    return isinstance(v, numbers.Integral) and not isinstance(v, bool | np.bool_)


def is_real(v: Any) -> bool:
    """Whether ``v`` is a real scalar (Python or NumPy), not a bool."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_)


def did_you_mean(name: str, choices: typing.Iterable[str]) -> str:
    """The hint ``" (did you mean 'a' or 'b'?)"`` naming the choices close to ``name``
    (difflib's ratio at least 0.6, and any that differs only in case), or "" when none is."""
    choices = list(choices)
    close = difflib.get_close_matches(name, choices, n=3, cutoff=0.6)
    close += [c for c in choices if c.lower() == name.lower() and c not in close]
    return f" (did you mean {' or '.join(map(repr, close))}?)" if close else ""


def check_int(name: str, v: Any, low: int | None = None) -> int:
    """``v`` as an int, or a TypeError/ValueError naming ``name``."""
    if not is_int(v):
        raise TypeError(f"{name}: expected an integer, got {v!r}")
    if low is not None and v < low:
        raise ValueError(f"{name}: expected an integer >= {low}, got {v!r}")
    return int(v)


def check_bool(name: str, v: Any) -> bool:
    """``v`` as a bool (True/False only), or a TypeError naming ``name``."""
    if not isinstance(v, bool | np.bool_):
        raise TypeError(f"{name}: expected True or False, got {v!r}")
    return bool(v)


def check_positive(name: str, v: Any) -> float:
    """``v`` as a finite float > 0, or a TypeError/ValueError naming ``name``."""
    if not is_real(v):
        raise TypeError(f"{name}: expected a finite positive number, got {v!r}")
    s = float(v)
    if not (np.isfinite(s) and s > 0):
        raise ValueError(f"{name}: expected a finite positive number, got {v!r}")
    return s


def as_numbers(values: Any, name: str) -> FloatArray:
    """``values`` as a float array, refusing what is not a real number.

    ``None`` (also inside an object array), complex numbers, strings and anything ``float()``
    cannot read raise a TypeError naming ``name``; ragged nesting raises a ValueError. Plain
    ``np.asarray(values, dtype=float)`` would turn None into NaN and drop imaginary parts.
    """
    if values is None:
        raise TypeError(f"{name}: got None, expected numbers")
    try:
        a = np.asarray(values)
    except (ValueError, TypeError) as exc:  # ragged nesting
        raise ValueError(f"{name}: expected an array of numbers, could not read {values!r} "
                         f"({exc})") from exc
    kind = a.dtype.kind
    if kind in "biuf":
        return a.astype(float)
    if kind == "c":
        raise TypeError(f"{name}: complex values cannot be minimised (got dtype {a.dtype}); "
                        "return real numbers, e.g. the real part or the modulus")
    if kind != "O":
        raise TypeError(f"{name}: expected numbers, got an array of dtype {a.dtype}")
    out = np.empty(a.shape)
    flat = out.reshape(-1)
    for i, e in enumerate(a.reshape(-1)):
        if e is None:
            raise TypeError(f"{name}: contains None at position {i}, expected numbers")
        if isinstance(e, complex | np.complexfloating):
            raise TypeError(f"{name}: complex value {e!r} at position {i} cannot be minimised; "
                            "return real numbers")
        if isinstance(e, str | bytes):
            raise TypeError(f"{name}: expected numbers, got {e!r} at position {i}")
        try:
            flat[i] = float(e)
        except (TypeError, ValueError, OverflowError) as exc:
            raise TypeError(f"{name}: expected numbers, got {e!r} at position {i}") from exc
    return out


@functools.cache
def _field_kinds(klass: type) -> tuple[tuple[str, frozenset[str], bool], ...]:
    """(name, scalar kinds among bool/int/float/str, None allowed) of each dataclass field."""
    hints = typing.get_type_hints(klass)
    out = []
    for f in dataclasses.fields(klass):
        t = hints.get(f.name, Any)
        args = typing.get_args(t) if isinstance(t, types.UnionType) or typing.get_origin(
            t) is typing.Union else (t,)
        kinds = frozenset(k.__name__ for k in args if k in (bool, int, float, str))
        out.append((f.name, kinds, type(None) in args))
    return tuple(out)


def check_config_fields(config: Any) -> None:
    """Check the scalar fields of a (frozen) config dataclass against their annotations.

    ``bool`` fields take only True/False; ``int`` fields any integer (NumPy integers are
    converted to ``int``); ``float`` fields any real number (NumPy scalars converted); ``str``
    fields a string; ``X | None`` fields also None. Call it first in ``__post_init__``, so the
    range checks that follow see Python scalars.

    Raises:
        TypeError: naming the field, the expected type and the value.
    """
    klass: Any = type(config)
    for name, kinds, optional in _field_kinds(klass):
        if not kinds:
            continue
        v = getattr(config, name)
        if v is None:
            if optional:
                continue
            raise TypeError(f"{name}: expected {_describe(kinds)}, got None")
        if "bool" in kinds:
            new: Any = check_bool(name, v)
        elif "float" in kinds:
            if not is_real(v):
                raise TypeError(f"{name}: expected {_describe(kinds)}, got {v!r}")
            new = int(v) if isinstance(v, np.integer) else float(v) if isinstance(v, np.floating) else v
        elif "int" in kinds:
            if not is_int(v):
                raise TypeError(f"{name}: expected {_describe(kinds)}, got {v!r}")
            new = int(v)
        else:
            if not isinstance(v, str):
                raise TypeError(f"{name}: expected {_describe(kinds)}, got {v!r}")
            new = v
        if new is not v:
            object.__setattr__(config, name, new)


def _describe(kinds: frozenset[str]) -> str:
    for k, text in (("bool", "True or False"), ("float", "a number"), ("int", "an integer"),
                    ("str", "a string")):
        if k in kinds:
            return text
    return "a value"  # pragma: no cover
