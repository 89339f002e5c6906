"""Rendering methods, one signature for all: ``method(scene, optics, **options) -> image``.

Barsky, Horn, Klein, Pang & Yu (2003), "Camera models and optical systems used in computer
graphics: part II, image-based techniques":

- ``slices``     blurring by discrete depth (§4), vrr's engine; ``simulate`` is it with an eye
- ``potmesil``   Potmesil & Chakravarty (1981), §2: each pixel spread over its own circle of
                 confusion, normalised (translucent in-focus occluders: Fig. 4, left)
- ``rokita``     Rokita (1993), §2: the circle of confusion as repeated 3×3 passes
- ``shinya``     Shinya (1994), §3: the ray distribution buffer, a depth test per lens direction
                 (opaque in-focus occluders: Fig. 4, right)
- ``reference``  the ground truth: accumulation over the lens (Haeberli–Akeley)
- ``compare``    methods side by side with their errors against the reference; figures
- ``quality``    the measured presets of ``simulate(quality=...)``
- ``common``     input checks and helpers the methods share

Every method takes a :class:`~vrr.scenes.scene.Scene` or a
:class:`~vrr.scenes.layers.LayeredScene` (the image-space methods flatten a layered scene to its
visible RGB-D image; only the reference sees the hidden layers), an
:class:`~vrr.optics.camera.Optics` (:class:`~vrr.optics.camera.ThinLens` or
:class:`~vrr.optics.eye_optics.EyeOptics`) and keyword-only options, and returns linear light,
float32, (H, W, C). :data:`METHODS` maps the names of ``vrr simulate --method`` to them;
:func:`render` looks a name up and calls it, :func:`method_options` lists its options.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable

import numpy as np

from vrr.checks import choice
from vrr.errors import VrrInputError
from vrr.methods.potmesil import potmesil
from vrr.methods.reference import reference
from vrr.methods.rokita import rokita
from vrr.methods.shinya import shinya
from vrr.methods.slices import simulate, slices
from vrr.optics.camera import Optics

#: The methods by name (``vrr simulate --method``), each ``method(scene, optics, **options)``.
METHODS: dict[str, Callable] = {
    "slices": slices,
    "potmesil": potmesil,
    "rokita": rokita,
    "shinya": shinya,
    "reference": reference,
}


def _method(method: str) -> Callable:
    return METHODS[choice(method, "method", METHODS)]


def method_options(method: str) -> tuple[str, ...]:
    """The keyword options the method named ``method`` accepts (for a command line to check)."""
    params = inspect.signature(_method(method)).parameters.values()
    return tuple(p.name for p in params if p.kind is inspect.Parameter.KEYWORD_ONLY)


def render(scene, optics: Optics, *, method: str = "slices", **options) -> np.ndarray:
    """Render ``scene`` through ``optics`` with the method named ``method`` (a key of
    :data:`METHODS`), passing ``options`` on as keywords; an option the method does not take
    raises :class:`~vrr.errors.VrrInputError` naming it and listing those it does."""
    fn = _method(method)
    unknown = sorted(set(options) - set(method_options(method)))
    if unknown:
        raise VrrInputError(f"method {method!r} takes no option {', '.join(map(repr, unknown))}; "
                            f"its options are {', '.join(map(repr, method_options(method)))}")
    return fn(scene, optics, **options)


__all__ = ["METHODS", "render", "method_options", "slices", "simulate", "potmesil", "rokita",
           "shinya", "reference"]
