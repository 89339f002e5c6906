"""Rendering methods, one signature for all: ``method(scene, optics, **options) -> image``.

Map of the package (Barsky, Horn, Klein, Pang & Yu 2003, "Camera models and optical systems used
in computer graphics: part II, image-based techniques"):

- :func:`slices`     Barsky et al.'s blurring by discrete depth (§4): the slicing engine,
                     :func:`vrr.composite.render_slices`, with the optics' kernels
- ``potmesil``       Potmesil & Chakravarty (1981), §2: each pixel spread over its own circle of
                     confusion, normalised (translucent in-focus occluders: Fig. 4, left)
- ``rokita``         Rokita (1993), §2: the circle of confusion as repeated 3×3 passes
- ``shinya``         Shinya (1994), §3: the ray distribution buffer, a depth test per lens
                     direction (opaque in-focus occluders: Fig. 4, right)
- :func:`reference`  the ground truth: accumulation over the lens (:mod:`vrr.reference`)
- ``_common``        input checks and helpers they share

Every method takes a :class:`vrr.scene.Scene` or a :class:`vrr.layers.LayeredScene` (the image-space
methods flatten a layered scene to its visible RGB-D image; only the reference sees the hidden
layers), an :class:`vrr.optics.Optics` (:class:`~vrr.optics.ThinLens` or
:class:`~vrr.optics.EyeOptics`) and keyword-only options, and returns linear light, float32,
(H, W, C). :data:`METHODS` maps the names of ``vrr simulate --method`` to them; :func:`render`
looks a name up and calls it, :func:`method_options` lists the options a method takes.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable

import numpy as np

from ..composite import render_slices
from ..errors import VrrInputError
from ..layers import LayeredScene
from ..optics import EyeOptics, Optics, ThinLens
from ..scene import Scene
from ._common import check_callables, check_optics, visible_scene
from .potmesil import potmesil
from .rokita import rokita
from .shinya import shinya


def slices(scene, optics, *, step_d: float = 0.125, occlusion_gap_d: float = 0.25,
           crop_energy: float = 0.999, workers: int | None = -1, max_memory_bytes=None,
           tile_px=None, explain: Callable | None = None,
           progress: Callable | None = None) -> np.ndarray:
    """Blurring by discrete depth: depth slices blurred by the optics' kernels, composited.

    With :class:`~vrr.optics.EyeOptics` this is :func:`vrr.simulate.simulate` (same kernels, same
    engine); with a :class:`~vrr.optics.ThinLens`, one kernel per slice from its IDF.

    Parameters
    ----------
    scene : vrr.scene.Scene or vrr.layers.LayeredScene
        The scene (a layered one is flattened first).
    optics : vrr.optics.Optics
        Thin lens or eye.
    step_d, occlusion_gap_d, crop_energy, workers, max_memory_bytes, explain, progress
        As for :func:`vrr.composite.render_slices` (slice spacing and gap in D; budget in bytes).
    tile_px : int, optional
        Render in tiles this many pixels a side (:func:`vrr.simulate.render_tiled`).

    Returns
    -------
    ndarray, float32, shape (H, W, C)
    """
    from ..simulate import explain_eye, render_tiled

    s = visible_scene(scene)
    check_optics(optics)
    check_callables(explain=explain, progress=progress)
    channels = s.rgb.shape[2]
    pitch = s.pixel_pitch_rad
    if explain is not None:
        if isinstance(optics, EyeOptics):
            state, _ = optics.light(channels)
            explain_eye(explain, optics.eye, state)
        else:
            explain(optics.describe())
    kw = dict(step_d=step_d, depth_order="descending", occlusion_gap_d=occlusion_gap_d,
              shared_kernel=optics.shared_kernel(channels), crop_energy=crop_energy,
              workers=workers, max_memory_bytes=max_memory_bytes, progress=progress,
              explain=explain)
    dmap = optics.defocus_map(s.depth_m)
    kernel_for = optics.kernel_for(pitch, channels=channels)
    if tile_px is None:
        return render_slices(s.rgb, dmap, kernel_for, **kw)
    return render_tiled(s.rgb, dmap, kernel_for, tile_px=tile_px, **kw)


def reference(scene, optics, *, n_pupil: int = 256, interpolation: str = "nearest",
              seed: int = 0, explain: Callable | None = None,
              progress: Callable | None = None) -> np.ndarray:
    """The ground truth: accumulation over the lens (geometric optics, :mod:`vrr.reference`).

    A :class:`~vrr.optics.ThinLens` goes to :func:`vrr.reference.thin_lens`, an
    :class:`~vrr.optics.EyeOptics` to :func:`vrr.reference.render_reference` with the same eye,
    pupil, accommodation and options. Rays carry no diffraction: a thin lens's 'disc' IDF is
    what they trace, and for 'airy' they are its geometric limit (as for an eye, see
    :mod:`vrr.reference`); a 'gaussian' IDF has no ray model and is refused.

    Parameters
    ----------
    scene : vrr.layers.LayeredScene or vrr.scene.Scene
        Layers for a true reference; a plain Scene is rendered as its one visible layer (with
        :class:`vrr.reference.SingleLayerWarning`).
    optics : vrr.optics.Optics
    n_pupil, interpolation, seed, explain, progress
        As for :func:`vrr.reference.render_reference`.

    Returns
    -------
    ndarray, float32, shape (H, W, C)
    """
    from ..reference import render_reference, thin_lens

    check_optics(optics)
    if not isinstance(scene, Scene | LayeredScene):
        raise VrrInputError(f"`scene` must be a vrr.scene.Scene or a vrr.layers.LayeredScene; "
                            f"got {type(scene).__name__}")
    if isinstance(optics, ThinLens):
        if optics.idf == "gaussian":
            raise VrrInputError("`idf` 'gaussian' has no ray model: the reference traces the "
                                "geometric lens (IDF 'disc'); use ThinLens(idf='disc') or "
                                "'airy' for the reference")
        if explain is not None:
            explain(optics.describe())
        return thin_lens(scene, aperture_mm=optics.aperture_mm, focus_m=optics.focus_m,
                         n_pupil=n_pupil, interpolation=interpolation, seed=seed,
                         explain=explain, progress=progress)
    if isinstance(optics, EyeOptics):
        o = optics
        return render_reference(scene, o.source_eye, pupil_mm=o.state.pupil_mm,
                                accommodation_d=o.accommodation_d,
                                monochromatic_nm=o.monochromatic_nm, lca=o.lca,
                                keep_tilt=o.keep_tilt, correct=o.correct, sce=o.sce,
                                n_pupil=n_pupil, interpolation=interpolation, seed=seed,
                                explain=explain, progress=progress)
    raise VrrInputError(f"`optics` {type(optics).__name__} has no reference renderer; use a "
                        f"ThinLens or an EyeOptics")


#: The methods by name (``vrr simulate --method``), each ``method(scene, optics, **options)``.
METHODS: dict[str, Callable] = {
    "slices": slices,
    "potmesil": potmesil,
    "rokita": rokita,
    "shinya": shinya,
    "reference": reference,
}


def _method(method: str) -> Callable:
    if method not in METHODS:
        raise VrrInputError(f"`method` must be one of {', '.join(repr(k) for k in METHODS)}; "
                            f"got {method!r}")
    return METHODS[method]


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


__all__ = ["METHODS", "render", "method_options", "slices", "potmesil", "rokita", "shinya",
           "reference"]
