"""Exceptions vrr raises for a user's mistake, so the CLI can tell them from bugs."""

import math


class VrrInputError(ValueError):
    """Bad input from the user: a malformed file, an impossible value, a request that cannot be met.

    The message is one line that names the file or parameter, the problem and the fix. The command
    line prints it and exits with status 2; any other exception is an internal failure (status 1).
    """


class SamplingError(VrrInputError):
    """A PSF request that cannot be sampled correctly (aliasing, memory, field too small)."""


def check_number(value, name: str, unit: str, *, positive=True, allow_inf=False) -> float:
    """``value`` as a float, or a :class:`VrrInputError` naming ``name``, its ``unit`` and value.

    Positive (or, with ``positive=False``, non-negative) and finite (``allow_inf``: +inf too).
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    ok = (v > 0 if positive else v >= 0) and (allow_inf or math.isfinite(v))
    if not ok:
        inf = " or inf" if allow_inf else ""
        sign = "positive" if positive else "non-negative"
        raise VrrInputError(f"`{name}` must be a {sign} number of {unit}{inf}; got {value!r}")
    return v
