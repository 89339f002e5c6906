"""Blurring by discrete depth (Barsky et al. 2003, §4), and ``simulate``: the patient's view.

:func:`slices` cuts the scene into slices ``step_d`` apart in defocus ΔD
(:mod:`vrr.engine.slicing`), blurs each with the optics' kernel for its defocus and composites them
by depth (:mod:`vrr.engine.composite`). :func:`simulate` is that method with a measured eye
(:class:`vrr.optics.eye_optics.EyeOptics`): the eye accommodates as a real one would (``A =
clamp(best_focus + 1/focus_m, 0, amplitude)``, or ``accommodation_d`` sets A), each pixel at depth z
has ``ΔD = A − 1/z``, and each slice is blurred with the eye's PSF for its defocus — its own
aberrations, plus ΔD, plus each wavelength's chromatic defocus, weighted into the sRGB channels, in
the patient's view (docs/conventions.md). One kernel per slice serves every channel when the scene
is monochrome (taken as luminance, V(λ)) or the light monochromatic.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable

import numpy as np

from vrr.checks import (
    MAX_BLUR_FRAMES,
    MAX_STEP_D,
    MIN_BLUR_LIMIT_PX,
    callables,
)
from vrr.checks import number as check_number
from vrr.engine.composite import render_slices
from vrr.engine.tiles import render_tiled
from vrr.errors import VrrInputError
from vrr.methods.common import check_optics, visible_scene
from vrr.methods.quality import describe, preset
from vrr.optics.eye import Eye
from vrr.optics.eye_optics import EYE_OPTIONS, EyeOptics, as_eye_optics, check_eye_options
from vrr.optics.psf import ARCMIN, DEFAULT_MAX_MEMORY_BYTES
from vrr.scenes.scene import Scene, check_near_depth

#: A slice's PSF work above which a render is warned to be slow: the FFT buffers of one PSF times
#: the wavelengths per slice, bytes. Time goes about with it: 1.5 GiB per PSF (100 D through a
#: 3 mm pupil) × 31 wavelengths took a minute a slice on 2 cores.
SLOW_SLICE_BYTES = 32 * 2**30


class SlowRenderWarning(UserWarning):
    """The kernels of a render are very costly to compute (minutes), though they fit."""


def _bytes(n) -> str:
    return f"{n / 2**30:.3g} GiB" if n >= 2**30 else f"{n / 2**20:.4g} MiB"


def check_blur(scene, optics, *, step_d=None, max_memory_bytes=None, defocus_d=None) -> None:
    """Refuse, before any kernel is made, a render whose blur is absurd or cannot fit in memory.

    For the defocus at each end of the scene's range (rounded out to the slices ``step_d`` D
    apart, when given) the optics' kernel size is worked out without making the kernel: for an
    eye (:class:`~vrr.optics.eye_optics.EyeOptics`) its kernel bank's size and the FFT buffers
    of its PSFs (:mod:`vrr.optics.psf`'s sampling rules), for other optics the circle of
    confusion. Refused (:class:`~vrr.errors.VrrInputError`, naming the defocus, the depth and
    what to change):

    - depths nearer than :data:`vrr.checks.MIN_DEPTH_M` (1 cm);
    - a kernel wider than :data:`vrr.checks.MAX_BLUR_FRAMES` (4) times the frame's larger side
      (and than :data:`vrr.checks.MIN_BLUR_LIMIT_PX` pixels): a field of view or depth in the
      wrong unit, whose render would be meaningless;
    - kernels (and an eye's PSF buffers) that need more than ``max_memory_bytes`` (default: a
      PSF's budget, :data:`vrr.optics.psf.DEFAULT_MAX_MEMORY_BYTES`).

    A :class:`SlowRenderWarning` says when an eye's PSFs of a slice at some defocus need more
    than :data:`SLOW_SLICE_BYTES` of buffers in all (a minute or more a slice). ``defocus_d``:
    the defocus map, when the caller has it.
    """
    s = visible_scene(scene)
    check_optics(optics)
    check_near_depth(s.depth_m, "`depth_m`")
    dmap = optics.defocus_map(s.depth_m) if defocus_d is None else np.asarray(defocus_d)
    pitch = s.pixel_pitch_rad
    height, width, channels = s.rgb.shape
    budget = DEFAULT_MAX_MEMORY_BYTES if max_memory_bytes is None else float(max_memory_bytes)
    limit = max(MAX_BLUR_FRAMES * max(height, width), MIN_BLUR_LIMIT_PX)
    eye = isinstance(optics, EyeOptics)
    bank = optics.kernel_bank(pitch, channels=channels) if eye else None
    where = "a smaller pupil (`pupil_mm`)" if eye else "a smaller aperture (`aperture_mm`)"
    ends = {}
    for at in (int(np.argmin(dmap)), int(np.argmax(dmap))):
        d = float(dmap.flat[at])
        if step_d is not None:  # the slice beyond it (a pixel between two slices uses both)
            k = d / step_d
            d = step_d * (math.floor(k + 1e-9) if d < 0 else math.ceil(k - 1e-9))
        ends[d] = float(s.depth_m.flat[at])
    for d, z in ends.items():
        here = f"ΔD {d:+.4g} D (depth {z:.3g} m)"
        if eye:
            n = bank.size_for(d)
        else:
            blur = float(optics.blur_diameter_px(d, pixel_pitch_rad=pitch))
            n = math.ceil(blur) + 2 if math.isfinite(blur) else math.inf
        if n > limit:
            across = f"{n:.3g}" if n > 1e6 else f"{int(n)}"
            raise VrrInputError(
                f"the blur at {here} would be {across} px across, more than {MAX_BLUR_FRAMES}× "
                f"this {width}×{height} frame (pixels of {pitch / ARCMIN:.3g}′): check the field "
                f"of view (`fov_deg`) and the depth unit (`depth_scale_m`), or use {where}")
        need, psf_bytes = 8.0 * n * n * channels, 0.0
        if eye:
            psf_bytes = bank.buffer_bytes(d, n)
            need = psf_bytes + 3.0 * 8 * n * n * bank.wavelengths_nm.size + 4.0 * n * n * channels
        if need > budget:
            raise VrrInputError(
                f"the kernels at {here} need about {_bytes(need)} ({n}×{n} px"
                + (f", PSF buffers of {_bytes(psf_bytes)}" if psf_bytes else "")
                + f"), more than the memory budget of {_bytes(budget)} (`max_memory_bytes`): "
                f"check the depth unit (`depth_scale_m`), use {where}, or raise "
                "`max_memory_bytes`")
        n_w = bank.wavelengths_nm.size if eye else 1
        if psf_bytes * n_w > SLOW_SLICE_BYTES:
            warnings.warn(
                f"the PSFs at {here} need {_bytes(psf_bytes)} of FFT buffers each, for {n_w} "
                "wavelengths a slice: this render may take minutes (a smaller pupil, depths "
                "nearer the focus or `monochromatic_nm` are faster)", SlowRenderWarning,
                stacklevel=3)



def slices(scene, optics, *, step_d: float = 0.125, occlusion_gap_d: float = 0.25,
           crop_energy: float = 0.999, workers: int | None = -1, max_memory_bytes=None,
           tile_px=None, explain: Callable | None = None,
           progress: Callable | None = None) -> np.ndarray:
    """Blurring by discrete depth: depth slices blurred by the optics' kernels, composited.

    Parameters
    ----------
    scene : vrr.scenes.scene.Scene or vrr.scenes.layers.LayeredScene
        The scene (a layered one is flattened first).
    optics : vrr.optics.camera.Optics
        Thin lens or eye (:class:`~vrr.optics.eye_optics.EyeOptics`: this is ``vrr.simulate``).
    step_d : float
        Slice spacing, D (default 1/8 D; at most :data:`vrr.checks.MAX_STEP_D`, 1 D).
    occlusion_gap_d : float
        Depth difference, D, beyond which nearer slices occlude farther ones (docs/compositing.md).
    crop_energy : float
        Energy kept when cropping each kernel (then renormalised), in (0, 1].
    workers : int
        Cores (−1: all; the result does not depend on it).
    max_memory_bytes : int, optional
        Budget for one slice's planes and one strip's FFT buffers, bytes.
    tile_px : int, optional
        Render in tiles this many pixels a side (:func:`vrr.engine.tiles.render_tiled`).
    explain, progress : callable, optional
        ``explain(line)`` receives the plan; ``progress(done, total)`` after each slice.

    Returns
    -------
    ndarray, float32, shape (H, W, C)
        Linear light, in the unit of the scene's colour.

    Raises
    ------
    VrrInputError
        Bad options, or a scene whose blur :func:`check_blur` refuses (depths nearer than 1 cm,
        kernels far wider than the frame or beyond the memory budget), before any kernel is made.
    """
    s = visible_scene(scene)
    check_optics(optics)
    callables(explain=explain, progress=progress)
    step_d = check_number(step_d, "step_d", "diopters", maximum=MAX_STEP_D,
                          why="slices farther apart blur each plane with a mix of kernels that "
                              "far off; the default is 1/8 D")
    channels = s.rgb.shape[2]
    if explain is not None:
        if isinstance(optics, EyeOptics):
            optics.explain(explain, channels=channels)
        else:
            explain(optics.describe())
        explain(f"scene: {s.rgb.shape[1]}×{s.rgb.shape[0]} px, {channels} channel(s), pixel "
                f"{s.pixel_pitch_rad * 1e3:.4g} mrad")
    kw = dict(step_d=step_d, depth_order="descending", occlusion_gap_d=occlusion_gap_d,
              shared_kernel=optics.shared_kernel(channels), crop_energy=crop_energy,
              workers=workers, max_memory_bytes=max_memory_bytes, progress=progress,
              explain=explain)
    dmap = optics.defocus_map(s.depth_m)
    check_blur(s, optics, step_d=step_d, max_memory_bytes=max_memory_bytes, defocus_d=dmap)
    kernel_for = optics.kernel_for(s.pixel_pitch_rad, channels=channels)
    if tile_px is None:
        image = render_slices(s.rgb, dmap, kernel_for, **kw)
    else:
        image = render_tiled(s.rgb, dmap, kernel_for, tile_px=tile_px, **kw)
    if not np.all(np.isfinite(image)):
        raise RuntimeError("the render produced non-finite values")
    return image


def simulate(scene: Scene, eye: Eye | EyeOptics | None = None, *, step_d=0.125,
             crop_energy=0.999, occlusion_gap_d=0.25, workers=-1, max_memory_bytes=None,
             tile_px=None, wavelengths_per_channel="spectral", quality=None,
             explain: Callable | None = None, progress: Callable | None = None,
             kernel_bank=None, **eye_options) -> np.ndarray:
    """The scene as ``eye`` sees it, in linear light: :func:`slices` with an EyeOptics.

    Parameters
    ----------
    scene : vrr.scenes.scene.Scene or vrr.scenes.layers.LayeredScene
        Linear RGB (or one channel), depth in metres, pixel pitch in radians.
    eye : vrr.optics.eye.Eye, vrr.optics.eye_optics.EyeOptics or None
        The measured eye (default: aberration-free, data at 555 nm) with the eye options below,
        or an EyeOptics that already holds them (then give none of them).
    pupil_mm : float
        Pupil diameter, mm (≤ the measured pupil).
    focus_m : float, optional
        Fixated distance, m (``inf`` allowed): the eye accommodates as a real one would.
    accommodation_d : float, optional
        Accommodation A, D (instead of ``focus_m``; no best-focus search).
    age_years, accommodation_max_d : float, optional
        Amplitude of accommodation: Hofstetter's average for an age (years), or given (D).
    monochromatic_nm : float, optional
        Every channel uses the monochromatic PSF at this wavelength, nm.
    lca, keep_tilt, correct, sce : bool
        Chromatic aberration (default on); keep the eye's tilt; the ideal sphero-cylindrical
        correction (j = 3, 4, 5 removed); Stiles–Crawford apodisation.
    step_d, crop_energy, occlusion_gap_d, workers, max_memory_bytes, tile_px, explain, progress
        As for :func:`slices`.
    wavelengths_per_channel : 'spectral' or int
        31 wavelengths per sRGB channel (default) or m per channel.
    quality : {'draft', 'standard', 'high'}, optional
        A preset on the measured accuracy–time front (:mod:`vrr.methods.quality`): it sets
        ``step_d``, ``crop_energy``, ``wavelengths_per_channel`` and the kernels' precision.
    kernel_bank : vrr.KernelBank, optional
        Kernels kept from an earlier render of the same eye, pupil, pixel pitch and light
        (``EyeOptics(...).kernel_bank(scene.pixel_pitch_rad, channels=3)``; any scene or focus):
        the slices it holds are not computed again (:meth:`EyeOptics.use_kernel_bank`).

    Returns
    -------
    ndarray, float32, shape (H, W, C)
        Linear light. ``EyeOptics(...).state`` gives the eye's accommodation and best focus.
    """
    if not isinstance(scene, Scene):
        raise VrrInputError("`scene` must be a vrr.Scene (see vrr.load_scene)")
    check_eye_options(eye_options, caller="simulate")
    chosen = None
    if quality is not None:
        chosen = preset(quality)
        step_d, crop_energy = chosen.step_d, chosen.crop_energy
        wavelengths_per_channel = chosen.wavelengths_per_channel
    optics = as_eye_optics(eye, eye_options, caller="simulate",
                           wavelengths_per_channel=wavelengths_per_channel,
                           max_memory_bytes=max_memory_bytes, workers=workers)
    if optics is eye and eye.wavelengths_per_channel != wavelengths_per_channel:
        raise VrrInputError(f"`wavelengths_per_channel` {wavelengths_per_channel!r} (or the "
                            f"quality preset's) differs from the EyeOptics' "
                            f"{eye.wavelengths_per_channel!r}; give it to EyeOptics")
    if kernel_bank is not None:
        optics.use_kernel_bank(kernel_bank, pixel_pitch_rad=scene.pixel_pitch_rad,
                               channels=scene.rgb.shape[2])
    if chosen is not None:
        optics.state.notes.append(describe(chosen.name))
        optics.kernel_bank(scene.pixel_pitch_rad,
                           channels=scene.rgb.shape[2]).precision = chosen.precision
    return slices(scene, optics, step_d=step_d, crop_energy=crop_energy,
                  occlusion_gap_d=occlusion_gap_d, workers=workers,
                  max_memory_bytes=max_memory_bytes, tile_px=tile_px, explain=explain,
                  progress=progress)


__all__ = ["slices", "simulate", "check_blur", "SlowRenderWarning", "EYE_OPTIONS"]
