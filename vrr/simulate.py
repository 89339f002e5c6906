"""Patient simulation: an RGB-D scene as a measured eye sees it, focused at a given distance.

The eye accommodates as a real one would (README, "Conventions"): fixating ``focus_m`` metres it
accommodates ``A = clamp(best_focus + 1/focus_m, 0, amplitude)``, or ``accommodation_d`` sets A
directly. Each pixel at depth z then has the defocus ``ΔD = A − 1/z``; the scene is cut into slices
``step_d`` apart in ΔD (:mod:`vrr.slicing`), and each slice is blurred with the eye's PSF for the
slice's defocus — its own aberrations, plus ``ΔD``, plus each wavelength's chromatic defocus,
weighted into the sRGB channels (:func:`vrr.psf.channel_psfs`) — in the patient's view, and the
slices are composited by depth (:mod:`vrr.composite`).

One kernel per slice serves every channel when the scene is monochrome (its channel is taken as
luminance: the PSFs are weighted by V(λ)) or when ``monochromatic_nm`` gives one wavelength.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .color import (
    CHANNEL_WAVELENGTHS_NM,
    channel_wavelengths,
    luminance_weights,
    srgb_channel_weights,
)
from .composite import render_slices
from .errors import VrrInputError
from .eye import DEFAULT_ACCOMMODATION_MAX_D, Eye, accommodation_amplitude_d
from .psf import ARCMIN, TAIL_MARGIN, PsfBank, required_size
from .scene import Scene


@dataclass
class EyeState:
    """What the eye does in a simulation (for ``--explain`` and scripts).

    Attributes: pupil_mm (mm), accommodation_d (A, D), best_focus_d (D, None when not searched),
    amplitude_d (D), focus_m (m or None), lca (bool), wavelengths_nm (nm), notes (why), and
    kernel_sizes: {slice ΔD (D): PSF size in pixels before cropping}, filled in by the render.
    """

    pupil_mm: float
    accommodation_d: float
    best_focus_d: float | None
    amplitude_d: float
    focus_m: float | None
    lca: bool
    wavelengths_nm: np.ndarray
    notes: list[str] = field(default_factory=list)
    kernel_sizes: dict = field(default_factory=dict)


def eye_state(eye: Eye, *, pupil_mm, focus_m=None, accommodation_d=None, age_years=None,
              accommodation_max_d=None) -> tuple[float, float | None, float]:
    """Accommodation A (D), the best focus used (D or None) and the amplitude (D).

    Exactly one of ``focus_m`` (fixation distance, m, ``inf`` allowed) and ``accommodation_d``
    (D, ≥ 0) is given. The amplitude is ``accommodation_max_d``, else Hofstetter's for
    ``age_years``, else the eye file's age, else 10 D.
    """
    if (focus_m is None) == (accommodation_d is None):
        raise VrrInputError("give exactly one of `focus_m` (--focus-m) and `accommodation_d` "
                            "(--accommodation-d)")
    if age_years is not None and accommodation_max_d is not None:
        raise VrrInputError("give at most one of `age` (--age) and `accommodation_max_d` "
                            "(--accommodation-max-d)")
    if accommodation_max_d is not None:
        amp = float(accommodation_max_d)
        if not (math.isfinite(amp) and amp >= 0):
            raise VrrInputError(f"`accommodation_max_d` must be ≥ 0 D; got {accommodation_max_d}")
    elif age_years is not None:
        amp = accommodation_amplitude_d(age_years)
    elif eye.age_years is not None:
        amp = accommodation_amplitude_d(eye.age_years)
    else:
        amp = DEFAULT_ACCOMMODATION_MAX_D
    if accommodation_d is not None:
        a = float(accommodation_d)
        if not (math.isfinite(a) and a >= 0):
            raise VrrInputError(
                f"`accommodation_d` must be a finite value ≥ 0 D; got {accommodation_d}")
        return a, None, amp
    f = float(focus_m)
    if not (f > 0) or math.isnan(f):
        raise VrrInputError(
            f"`focus_m` must be a positive distance in metres or inf; got {focus_m}")
    bf = 0.0 if eye.is_aberration_free else eye.best_focus_d(pupil_mm)
    return min(max(bf + 1.0 / f, 0.0), amp), bf, amp


@dataclass
class Light:
    """Which wavelengths make each channel: ``weights`` (channels × wavelengths, rows sum 1)."""

    wavelengths_nm: np.ndarray
    weights: np.ndarray
    shared: bool  # one kernel serves every channel


def prepare_eye(eye: Eye | None, *, pupil_mm, channels, focus_m=None, accommodation_d=None,
                age_years=None, accommodation_max_d=None, monochromatic_nm=None, lca=True,
                keep_tilt=False, correct=False, sce=False, wavelengths_per_channel="spectral"):
    """What every renderer of an eye needs: the eye (corrected), its state and the light.

    Checks the pupil (mm, ≤ the measured pupil), applies ``correct``, solves the accommodation
    (:func:`eye_state`) and chooses the wavelengths: monochromatic at ``monochromatic_nm`` (nm,
    380–780), luminance (V(λ)) for a one-channel scene, or the sRGB channel sensitivities over
    400–700 nm in 10 nm steps (or ``wavelengths_per_channel`` of them per channel:
    :func:`vrr.color.channel_wavelengths`). Returns ``(eye, EyeState, Light)``; the notes say why.
    """
    eye = Eye.aberration_free() if eye is None else eye
    if not isinstance(eye, Eye):
        raise VrrInputError(f"`eye` must be a vrr.eye.Eye or None; got {type(eye).__name__}")
    try:
        p = float(pupil_mm)
    except (TypeError, ValueError):
        p = float("nan")
    if not (math.isfinite(p) and p > 0):
        raise VrrInputError(f"`pupil_mm` must be a positive diameter in mm; got {pupil_mm!r}")
    if not math.isinf(eye.pupil_mm) and p > eye.pupil_mm * (1 + 1e-12):
        raise VrrInputError(f"`pupil_mm` must not exceed the measured pupil "
                            f"({eye.pupil_mm:g} mm); got {p:g}")
    notes = []
    if correct:
        eye = eye.corrected()
        notes.append("correction: ideal sphero-cylinder (j = 3, 4, 5 removed at the measured "
                     "pupil)")
    a, bf, amp = eye_state(eye, pupil_mm=p, focus_m=focus_m, accommodation_d=accommodation_d,
                           age_years=age_years, accommodation_max_d=accommodation_max_d)
    if monochromatic_nm is not None:
        try:
            w = float(monochromatic_nm)
        except (TypeError, ValueError):
            w = float("nan")
        if not (math.isfinite(w) and 380 <= w <= 780):
            raise VrrInputError(
                f"`monochromatic_nm` must be within 380–780 nm; got {monochromatic_nm!r}")
        light = Light(np.array([w]), np.ones((1, 1)), True)
        notes.append(f"light: monochromatic {w:g} nm for every channel")
    elif channels == 1:
        light = Light(CHANNEL_WAVELENGTHS_NM, luminance_weights(CHANNEL_WAVELENGTHS_NM), True)
        notes.append("light: monochrome scene taken as luminance, V(λ) over 400–700 nm")
    elif wavelengths_per_channel == "spectral":
        light = Light(CHANNEL_WAVELENGTHS_NM, srgb_channel_weights(CHANNEL_WAVELENGTHS_NM),
                      False)
        notes.append("light: sRGB channels, each weighting 400–700 nm (10 nm steps) by the "
                     "CIE 1931 functions in linear sRGB")
    else:
        wl, wts = channel_wavelengths(wavelengths_per_channel)
        light = Light(wl, wts, False)
        notes.append(f"light: sRGB channels, {wavelengths_per_channel} wavelength(s) each "
                     f"({', '.join(f'{v:.0f}' for v in wl)} nm: equal-weight strata of the "
                     "CIE 1931 channel sensitivities)")
    notes.append(f"chromatic aberration: {'on' if lca else 'off (--no-lca)'} "
                 f"(re the eye data's {eye.wavelength_nm:g} nm)")
    notes.append("tilt: " + ("kept (--keep-tilt)" if keep_tilt
                             else "dropped (it only shifts the image)"))
    notes.append(f"Stiles–Crawford: {'on' if sce else 'off'}")
    state = EyeState(p, a, bf, amp, focus_m, lca, light.wavelengths_nm, notes)
    return eye, state, light


def explain_eye(explain, eye: Eye, state: EyeState) -> None:
    """Give ``explain`` the eye, its focus and the notes (the first lines of ``--explain``)."""
    if explain is None:
        return
    explain(f"eye: {eye.name or 'aberration-free'} ({eye.side}), pupil {state.pupil_mm:g} mm, "
            f"data at {eye.wavelength_nm:g} nm")
    if state.best_focus_d is not None:
        explain(f"focus: fixating {state.focus_m:g} m, best focus {state.best_focus_d:+.3f} D, "
                f"amplitude {state.amplitude_d:g} D → accommodation A = "
                f"{state.accommodation_d:.3f} D")
    else:
        explain(f"focus: accommodation A = {state.accommodation_d:.3f} D (given)")
    for line in state.notes:
        explain(line)


def defocus_map(depth_m, accommodation_d) -> np.ndarray:
    """ΔD = A − 1/z per pixel, D (float64); depth in metres, ``+inf`` allowed (1/z = 0)."""
    z = np.asarray(depth_m, dtype=np.float64)
    if np.any(~(z > 0)):
        raise VrrInputError(
            "`depth_m` must be > 0 m (or +inf) everywhere; fill missing depth first")
    return accommodation_d - 1.0 / z


class _KernelBank:
    """Patient-view kernels per slice, computed on first request for all channels of a slice.

    One :class:`vrr.psf.PsfBank` serves every slice, so each wavelength's coefficients and pupil
    functions are built once and a slice costs its FFTs (benchmarks/simulate.py's 20 slices × 31
    wavelengths on 2 cores: 3.2 s with a fresh psf_bank per slice, 0.8 s).
    """

    def __init__(self, eye, *, pupil_mm, pixel_arcmin, weights, wavelengths_nm, lca, keep_tilt,
                 sce, max_memory_bytes, workers):
        self.eye = eye
        # What the kernels are; benchmarks/accuracy.py sets kw["precision"] to study complex128.
        self.kw = dict(pupil_mm=pupil_mm, pixel_arcmin=pixel_arcmin, lca=lca,
                       keep_tilt=keep_tilt, sce=sce, view="patient", precision="single",
                       max_memory_bytes=max_memory_bytes, workers=workers)
        self.bank = PsfBank(eye, wavelengths_nm=wavelengths_nm, **self.kw)
        self.weights = weights
        self.wavelengths = wavelengths_nm
        self.cache: dict[float, np.ndarray] = {}
        self.sizes: dict[float, int] = {}
        b = self.bank
        lo, hi = int(np.argmin(b.wavelengths_nm)), int(np.argmax(b.wavelengths_nm))
        self._ends = [(b.wavelengths_nm[k], b.coefficients[k]) for k in (lo, hi)]

    def _size(self, d):
        # |ΔD + chromatic defocus| is largest at an end of the spectrum: size for both ends.
        b = self.bank
        return max(required_size(c, pupil_mm=b.pupil_mm, wavelength_nm=w,
                                 pixel_arcmin=b.pixel_arcmin, defocus_d=d,
                                 margin=TAIL_MARGIN) for w, c in self._ends)

    def kernels(self, d):
        key = round(float(d), 9)
        if key not in self.cache:
            import warnings

            from .psf import TruncationWarning

            size = self._size(d)
            with warnings.catch_warnings():
                # rendering kernels are cropped to a stated energy anyway (crop_energy)
                warnings.simplefilter("ignore", TruncationWarning)
                self.bank.precision = self.kw["precision"]
                bank = self.bank.psfs([d], size)[0]
            self.cache[key] = np.einsum("cw,wij->cij", self.weights, bank).astype(np.float32)
            self.sizes[key] = size
        return self.cache[key]

    def __call__(self, d, channel):
        k = self.kernels(d)
        return k[0 if channel is None else channel]


#: How far, in kernel radii, a rendered pixel can depend on the scene: its own blur, the blur of
#: the layers that show through a blurred occluder, and the reconstruction behind it.
TILE_REACH_RADII = 3


def render_tiled(rgb, defocus_d, kernel_for, *, tile_px, step_d=0.125, shared_kernel=False,
                 crop_energy=0.999, progress=None, explain=None, **kwargs):
    """:func:`vrr.composite.render_slices` over tiles with an overlap that covers its reach.

    Each tile of ``tile_px``² pixels is rendered with a margin of ``TILE_REACH_RADII`` times the
    largest cropped kernel radius of the whole scene's slices (the same kernels everywhere), and
    its centre kept; only the frame's own borders are edge-replicated. The result equals the
    untiled render wherever no hidden part is reconstructed from further away than the margin
    (tests/test_tiles.py forces small tiles on a small image). Memory then scales with the tile.

    Parameters
    ----------
    rgb, defocus_d, kernel_for, step_d, shared_kernel, crop_energy, kwargs
        As for :func:`vrr.composite.render_slices`.
    tile_px : int
        Tile side, pixels (≥ 1).
    """
    from .blur import crop_kernel
    from .slicing import plan_slices

    if int(tile_px) != tile_px or tile_px < 1:
        raise VrrInputError(f"`tile_px` must be a whole number of pixels ≥ 1; got {tile_px}")
    tile_px = int(tile_px)
    rgb = np.asarray(rgb, dtype=np.float32)
    h, w = defocus_d.shape
    plan = plan_slices(defocus_d, step_d=step_d)
    radius = 0
    for sl in plan.slices:
        for c in ([None] if shared_kernel else range(rgb.shape[2])):
            k = crop_kernel(kernel_for(sl.defocus_d, c), energy=crop_energy)
            radius = max(radius, k.shape[0] // 2)
    margin = TILE_REACH_RADII * radius + 1
    tiles = [(r0, c0) for r0 in range(0, h, tile_px) for c0 in range(0, w, tile_px)]
    if explain is not None:
        explain(f"tiles: {len(tiles)} of {tile_px}² px with a margin of {margin} px "
                f"({TILE_REACH_RADII} × the largest kernel radius, {radius} px)")
    out = np.empty_like(rgb)
    for i, (r0, c0) in enumerate(tiles):
        r1, c1 = min(r0 + tile_px, h), min(c0 + tile_px, w)
        R0, R1 = max(0, r0 - margin), min(h, r1 + margin)
        C0, C1 = max(0, c0 - margin), min(w, c1 + margin)
        part = render_slices(rgb[R0:R1, C0:C1], defocus_d[R0:R1, C0:C1], kernel_for,
                             step_d=step_d, shared_kernel=shared_kernel,
                             crop_energy=crop_energy, **kwargs)
        out[r0:r1, c0:c1] = part[r0 - R0:r1 - R0, c0 - C0:c1 - C0]
        if progress is not None:
            progress(i + 1, len(tiles))
    return out


def simulate(scene: Scene, eye: Eye | None = None, *, pupil_mm, focus_m=None,
             accommodation_d=None, age_years=None, accommodation_max_d=None, step_d=0.125,
             monochromatic_nm=None, lca=True, keep_tilt=False, correct=False, sce=False,
             crop_energy=0.999, occlusion_gap_d=0.25, workers=-1, max_memory_bytes=None,
             explain: Callable | None = None, progress: Callable | None = None,
             tile_px=None, wavelengths_per_channel="spectral", quality=None,
             return_state=False):
    """The scene as ``eye`` sees it, in linear light.

    Parameters
    ----------
    scene : vrr.scene.Scene
        Linear RGB (or one channel), depth in metres, pixel pitch in radians.
    eye : vrr.eye.Eye, optional
        The measured eye; default an aberration-free eye (data at 555 nm).
    pupil_mm : float
        Pupil diameter, mm (≤ the measured pupil).
    focus_m : float, optional
        Fixated distance, m (``inf`` allowed): the eye accommodates as a real one would.
    accommodation_d : float, optional
        Accommodation A, D (instead of ``focus_m``; no best-focus search).
    age_years, accommodation_max_d : float, optional
        Amplitude of accommodation: Hofstetter's average for an age (years), or given (D).
    step_d : float
        Slice spacing, D (default 1/8 D).
    monochromatic_nm : float, optional
        Every channel uses the monochromatic PSF at this wavelength, nm.
    lca : bool
        Longitudinal chromatic aberration (default on).
    keep_tilt : bool
        Keep the eye's tilt (it shifts the image).
    correct : bool
        The eye wears its ideal sphero-cylindrical correction (j = 3, 4, 5 removed).
    sce : bool
        Stiles–Crawford apodisation.
    crop_energy : float
        Energy kept when cropping each kernel (then renormalised).
    occlusion_gap_d : float
        Depth difference, D, beyond which nearer slices occlude farther ones
        (:mod:`vrr.composite`).
    workers : int
        scipy.fft threads (−1: all cores).
    max_memory_bytes : int, optional
        Budget for one slice's or one PSF's FFT buffers, bytes.
    explain, progress : callable, optional
        ``explain(line)`` receives the plan; ``progress(done, total)`` after each slice.
    tile_px : int, optional
        Render in tiles of this many pixels a side (bounded memory; :func:`render_tiled`).
    wavelengths_per_channel : 'spectral' or int
        31 wavelengths per sRGB channel (default) or m per channel
        (:func:`vrr.color.channel_wavelengths`).
    quality : {'draft', 'standard', 'high'}, optional
        A preset on the measured accuracy–time front (:mod:`vrr.quality`); it sets ``step_d``,
        ``crop_energy`` and ``wavelengths_per_channel`` (overriding the arguments).
    return_state : bool
        Also return the :class:`EyeState`.

    Returns
    -------
    ndarray, float32, shape (H, W, C)
        Linear light; with ``return_state``, ``(image, state)``.
    """
    if not isinstance(scene, Scene):
        raise VrrInputError("`scene` must be a vrr.scene.Scene (see vrr.scene.load_scene)")
    channels = scene.rgb.shape[2]
    preset = None
    if quality is not None:
        from .quality import preset as quality_preset

        preset = quality_preset(quality)
        step_d, crop_energy = preset.step_d, preset.crop_energy
        wavelengths_per_channel = preset.wavelengths_per_channel
    eye, state, light = prepare_eye(
        eye, pupil_mm=pupil_mm, channels=channels, focus_m=focus_m,
        accommodation_d=accommodation_d, age_years=age_years,
        accommodation_max_d=accommodation_max_d, monochromatic_nm=monochromatic_nm, lca=lca,
        keep_tilt=keep_tilt, correct=correct, sce=sce,
        wavelengths_per_channel=wavelengths_per_channel)
    if preset is not None:
        from .quality import describe

        state.notes.append(describe(preset.name))
    p, a, wl, weights, shared = (state.pupil_mm, state.accommodation_d, light.wavelengths_nm,
                                 light.weights, light.shared)
    pitch_arcmin = scene.pixel_pitch_rad / ARCMIN
    explain_eye(explain, eye, state)
    if explain is not None:
        explain(f"scene: {scene.rgb.shape[1]}×{scene.rgb.shape[0]} px, {channels} channel(s), "
                f"pixel {pitch_arcmin:.3f}′")
    bank = _KernelBank(eye, pupil_mm=p, pixel_arcmin=pitch_arcmin, weights=weights,
                       wavelengths_nm=wl, lca=lca, keep_tilt=keep_tilt, sce=sce,
                       max_memory_bytes=max_memory_bytes, workers=workers)
    dmap = defocus_map(scene.depth_m, a)
    kw = dict(step_d=step_d, depth_order="descending", occlusion_gap_d=occlusion_gap_d,
              shared_kernel=shared, crop_energy=crop_energy, workers=workers,
              max_memory_bytes=max_memory_bytes)
    if tile_px is None:
        image = render_slices(scene.rgb, dmap, bank, progress=progress, explain=explain, **kw)
    else:
        image = render_tiled(scene.rgb, dmap, bank, tile_px=tile_px, progress=progress,
                             explain=explain, **kw)
    if not np.all(np.isfinite(image)):
        raise RuntimeError("simulation produced non-finite values")
    state.kernel_sizes = dict(bank.sizes)
    return (image, state) if return_state else image
