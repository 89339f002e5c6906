"""Argument checks every layer shares: numbers with units, counts, fractions, choices, callables.

Each check returns the value converted (a float or an int) or raises
:class:`~vrr.errors.VrrInputError` with one line that names the parameter, what it must be and
the value given (docs/conventions.md, "Files and the command line").
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from vrr.errors import VrrInputError


def as_float(value) -> float:
    """``float(value)``, or NaN when it is no number (so one range test rejects both)."""
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        return float("nan")


def number(value, name: str, unit: str, *, positive=True, allow_inf=False, maximum=None) -> float:
    """``value`` as a float: positive (or, ``positive=False``, ≥ 0) and finite.

    ``allow_inf``: +inf passes too. ``maximum``: the largest value that makes sense (inclusive),
    named in the message. ``unit`` is written out in the message ("mm", "diopters").
    """
    v = as_float(value)
    ok = (v > 0 if positive else v >= 0) and (allow_inf or math.isfinite(v))
    if not ok:
        inf = " or inf" if allow_inf else ""
        sign = "positive" if positive else "non-negative"
        raise VrrInputError(f"`{name}` must be a {sign} number of {unit}{inf}; got {value!r}")
    if maximum is not None and v > maximum:
        raise VrrInputError(f"`{name}` must be at most {maximum:g} {unit}; got {value!r}")
    return v


def finite(value, name: str, unit: str) -> float:
    """``value`` as a finite float of either sign."""
    v = as_float(value)
    if not math.isfinite(v):
        raise VrrInputError(f"`{name}` must be a finite number of {unit}; got {value!r}")
    return v


def count(value, name: str, *, minimum: int = 1) -> int:
    """``value`` as an int ≥ ``minimum`` (a whole number; bools refused)."""
    if isinstance(value, bool):
        ok = False
    else:
        try:
            v = int(value)
            ok = v == value and v >= minimum
        except (TypeError, ValueError, OverflowError):
            ok = False
    if not ok:
        raise VrrInputError(f"`{name}` must be a whole number ≥ {minimum}; got {value!r}")
    return v


def fraction(value, name: str) -> float:
    """``value`` as a float in (0, 1]."""
    v = as_float(value)
    if not 0 < v <= 1:
        raise VrrInputError(f"`{name}` must be a fraction in (0, 1]; got {value!r}")
    return v


def choice(value, name: str, options: Iterable):
    """``value`` if it is one of ``options`` (a mapping's keys or a sequence), else the error
    that lists them."""
    options = tuple(options)
    if value not in options:
        raise VrrInputError(f"`{name}` must be one of {', '.join(repr(k) for k in options)}; "
                            f"got {value!r}")
    return value


def callables(**fns) -> None:
    """Each keyword's value is callable or None (``explain``, ``progress``)."""
    for name, fn in fns.items():
        if fn is not None and not callable(fn):
            raise VrrInputError(f"`{name}` must be callable or None; got {fn!r}")


def seed(value, name: str = "seed") -> int:
    """A random seed: a whole number ≥ 0."""
    ok = isinstance(value, int | np.integer) and not isinstance(value, bool) and value >= 0
    if not ok:
        raise VrrInputError(f"`{name}` must be a whole number ≥ 0; got {value!r}")
    return int(value)


__all__ = ["as_float", "number", "finite", "count", "fraction", "choice", "callables", "seed"]
