"""Argument checks every layer shares: numbers with units, counts, fractions, choices, callables.

Each check returns the value converted (a float or an int) or raises
:class:`~vrr.errors.VrrInputError` with one line that names the parameter, what it must be and
the value given (docs/conventions.md, "Files and the command line").

It also holds the bounds on physical values that any eye or scene respects. A value outside them
is a mistake (a unit slip, a typo), refused with a message before any work, instead of being met
by an allocation failure or hours of computing; the command line's option help states them.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from vrr.errors import VrrInputError

# --- Bounds on physical values ---------------------------------------------------------------

#: Pupil diameter, mm. A human pupil spans about 1.5 mm (bright light, old age) to 8–9 mm (dark,
#: young, or dilated); 0.5–10 mm holds them all with room to spare. Where an eye was measured,
#: its measured pupil bounds it further.
PUPIL_MM_RANGE = (0.5, 10.0)

#: Accommodation A and its amplitude, diopters. A child's amplitude is about 15–20 D
#: (Hofstetter's average, 18.5 − 0.3·age); his maximum, 25 − 0.4·age, bounds every eye: no eye
#: accommodates more than 25 D.
MAX_ACCOMMODATION_D = 25.0

#: Nearest fixation distance, metres: 1/MAX_ACCOMMODATION_D, 4 cm. Nearer is not a fixation (an
#: emmetrope would need more accommodation than any eye has).
MIN_FIXATION_M = 1.0 / MAX_ACCOMMODATION_D

#: Nearest scene depth, metres. Nothing an eye sees lies nearer than 1 cm (100 D of vergence, a
#: blur of 0.3 rad, 17°, through a 3 mm pupil); such depths are a unit slip
#: (millimetres read as metres: ``--depth-scale-m``) or a broken depth map.
MIN_DEPTH_M = 0.01

#: Largest Zernike coefficient, µm (10 mm of RMS wavefront). A −20 D eye over 8 mm has a defocus
#: coefficient of about 46 µm; beyond this bound a value is a unit slip (nm or waves read as µm)
#: and its phase would overflow the PSF's arithmetic.
MAX_COEFFICIENT_UM = 1e4

#: Largest added defocus, diopters: as much as the nearest depth (1 cm) adds.
MAX_DEFOCUS_D = 1.0 / MIN_DEPTH_M

#: Widest slice spacing of blurring by discrete depth, diopters. A plane between two slices is
#: blurred with a mix of their kernels; 1 D apart, that is already a coarse preview (the default
#: is 1/8 D, the presets 1/16 to 1/4 D).
MAX_STEP_D = 1.0

#: Largest linear colour value, in any unit (the sun is about 1.6·10⁹ cd/m²; photon radiances
#: reach 10²¹). Above it, the float32 sums of a blur over a frame may overflow.
MAX_COLOUR = 1e25

#: Widest thin-lens aperture, mm: no camera lens is a metre across.
MAX_APERTURE_MM = 1000.0

#: How many times the frame's larger side a blur kernel may span. Wider, each output pixel is an
#: average over mostly replicated border: the render is meaningless and its kernels' cost is
#: out of all proportion (a field of view or a depth in the wrong unit).
MAX_BLUR_FRAMES = 4

#: Kernels up to this many pixels across are never refused as wider than the frame (a tiny test
#: scene may well be smaller than its blur).
MIN_BLUR_LIMIT_PX = 255


def as_float(value) -> float:
    """``float(value)``, or NaN when it is no number (so one range test rejects both)."""
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        return float("nan")


def number(value, name: str, unit: str, *, positive=True, allow_inf=False, maximum=None,
           minimum=None, why: str = "") -> float:
    """``value`` as a float: positive (or, ``positive=False``, ≥ 0) and finite.

    ``allow_inf``: +inf passes too. ``minimum``, ``maximum``: the smallest and largest values that
    make sense (inclusive), named in the message with ``why`` (a reason, e.g. "no eye's pupil is
    larger"). ``unit`` is written out in the message ("mm", "diopters").
    """
    v = as_float(value)
    ok = (v > 0 if positive else v >= 0) and (allow_inf or math.isfinite(v))
    if not ok:
        inf = " or inf" if allow_inf else ""
        sign = "positive" if positive else "non-negative"
        raise VrrInputError(f"`{name}` must be a {sign} number of {unit}{inf}; got {value!r}")
    because = f" ({why})" if why else ""
    if maximum is not None and v > maximum:
        raise VrrInputError(f"`{name}` must be at most {maximum:g} {unit}{because}; "
                            f"got {value!r}")
    if minimum is not None and v < minimum:
        raise VrrInputError(f"`{name}` must be at least {minimum:g} {unit}{because}; "
                            f"got {value!r}")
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


def path(value, name: str = "path"):
    """A file name: a str or path-like object, as a pathlib.Path (a swapped argument, such as an
    image given where the file name goes, is named instead of failing inside pathlib)."""
    import os
    from pathlib import Path

    if not isinstance(value, str | os.PathLike):
        raise VrrInputError(f"`{name}` must be a file name (str or path); got "
                            f"{type(value).__name__}")
    return Path(value)


def seed(value, name: str = "seed") -> int:
    """A random seed: a whole number ≥ 0."""
    ok = isinstance(value, int | np.integer) and not isinstance(value, bool) and value >= 0
    if not ok:
        raise VrrInputError(f"`{name}` must be a whole number ≥ 0; got {value!r}")
    return int(value)


__all__ = ["PUPIL_MM_RANGE", "MAX_ACCOMMODATION_D", "MIN_FIXATION_M", "MIN_DEPTH_M",
           "MAX_STEP_D", "MAX_COLOUR", "MAX_APERTURE_MM", "MAX_BLUR_FRAMES", "MIN_BLUR_LIMIT_PX",
           "as_float", "number", "finite", "count", "fraction", "choice", "callables", "path",
           "seed"]
