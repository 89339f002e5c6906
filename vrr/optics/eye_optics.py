"""A measured eye as optics: its accommodation, the light it sees in, its kernels and rays.

:class:`EyeOptics` is what every rendering method is given for a patient (``vrr.simulate`` is the
slices method with it): the eye corrected or not, accommodated as a real one would
(:func:`vrr.optics.focus.eye_state`), the wavelengths that make each channel (:class:`Light`),
its per-slice kernels (:class:`vrr.optics.psf.KernelBank`: aberrations, defocus, chromatic
defocus, sRGB channel weights, the patient view) and its rays (:func:`vrr.optics.pupil.eye_rays`).
The blur diameter is the first-order geometric size of the eye's *effective* defocus,
``pupil·|ΔD − best_focus|``: the scene's ``ΔD = A − 1/z`` plus the eye's own refraction, which its
kernels and rays contain through its coefficients (:meth:`EyeOptics.blur_diameter_rad`); its
higher-order aberrations and chromatic blur are not counted.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vrr.checks import as_float, finite, number
from vrr.color import (
    CHANNEL_WAVELENGTHS_NM,
    channel_wavelengths,
    luminance_weights,
    srgb_channel_weights,
)
from vrr.errors import VrrInputError
from vrr.optics.camera import Optics
from vrr.optics.eye import Eye
from vrr.optics.focus import EyeState, eye_state
from vrr.optics.psf import ARCMIN, KernelBank
from vrr.optics.pupil import Rays, eye_rays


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
        raise VrrInputError(f"`eye` must be a vrr.Eye or None; got {type(eye).__name__}")
    p = number(pupil_mm, "pupil_mm", "mm")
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
        w = as_float(monochromatic_nm)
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
    explain(f"eye: {eye.name or 'aberration-free'} ({eye.side_label}), pupil "
            f"{state.pupil_mm:g} mm, data at {eye.wavelength_nm:g} nm")
    if state.best_focus_d is not None:
        explain(f"focus: fixating {state.focus_m:g} m, best focus {state.best_focus_d:+.3f} D, "
                f"amplitude {state.amplitude_d:g} D → accommodation A = "
                f"{state.accommodation_d:.3f} D")
    else:
        explain(f"focus: accommodation A = {state.accommodation_d:.3f} D (given)")
    for line in state.notes:
        explain(line)


class EyeOptics(Optics):
    """A measured eye at a pupil, accommodated as a real one would: the optics of ``vrr.simulate``.

    Parameters
    ----------
    eye : vrr.optics.eye.Eye, optional
        The eye; default an aberration-free eye (data at 555 nm).
    pupil_mm : float
        Pupil diameter, mm (≤ the measured pupil).
    focus_m, accommodation_d, age_years, accommodation_max_d
        The accommodation A (D): fixating ``focus_m`` metres (best-focus search, ``inf``
        allowed) or A given in diopters; the amplitude from an age (years) or given (D).
    monochromatic_nm : float, optional
        One wavelength (nm, 380–780) for every channel.
    lca, keep_tilt, correct, sce : bool
        Chromatic aberration (default on), keep the eye's tilt, ideal sphero-cylindrical
        correction, Stiles–Crawford apodisation — as for ``simulate``.
    wavelengths_per_channel : 'spectral' or int
        31 wavelengths per sRGB channel (default) or m per channel
        (:func:`vrr.color.channel_wavelengths`).
    max_memory_bytes : int, optional
        Budget for one PSF's FFT buffers, bytes.
    workers : int
        scipy.fft threads for the PSFs (−1: all cores).

    Attributes
    ----------
    eye : vrr.optics.eye.Eye
        The eye as it renders (corrected when ``correct``).
    source_eye : vrr.optics.eye.Eye
        The eye as given.
    state : vrr.optics.focus.EyeState
        Accommodation, best focus, amplitude and notes (for three-channel scenes; :meth:`light`
        gives those of a one-channel scene).
    """

    def __init__(self, eye: Eye | None = None, *, pupil_mm, focus_m=None, accommodation_d=None,
                 age_years=None, accommodation_max_d=None, monochromatic_nm=None, lca=True,
                 keep_tilt=False, correct=False, sce=False, wavelengths_per_channel="spectral",
                 max_memory_bytes=None, workers=-1):
        self.source_eye = Eye.aberration_free() if eye is None else eye
        self._options = dict(
            pupil_mm=pupil_mm, focus_m=focus_m, accommodation_d=accommodation_d,
            age_years=age_years, accommodation_max_d=accommodation_max_d,
            monochromatic_nm=monochromatic_nm, lca=bool(lca), keep_tilt=bool(keep_tilt),
            correct=bool(correct), sce=bool(sce),
            wavelengths_per_channel=wavelengths_per_channel)
        self.eye, self.state, light = prepare_eye(self.source_eye, channels=3, **self._options)
        self._lights = {3: (self.state, light)}
        self.monochromatic_nm = monochromatic_nm
        self.wavelengths_per_channel = wavelengths_per_channel
        self.lca, self.keep_tilt, self.correct, self.sce = bool(lca), bool(keep_tilt), \
            bool(correct), bool(sce)
        self.max_memory_bytes = max_memory_bytes
        self.workers = workers
        self._banks: dict = {}
        self._best_focus: float | None = None

    def __repr__(self):
        return (f"EyeOptics({self.eye.name or 'aberration-free'!r}, pupil_mm="
                f"{self.state.pupil_mm:g}, accommodation_d={self.state.accommodation_d:.4g})")

    @property
    def focus_d(self) -> float:
        return self.state.accommodation_d

    @property
    def aperture_mm(self) -> float:
        return self.state.pupil_mm

    @property
    def accommodation_d(self) -> float:
        """Accommodation A, D."""
        return self.state.accommodation_d

    @property
    def best_focus_d(self) -> float:
        """The eye's best focus at this pupil and the data wavelength, D (−3 for a −3 D myope).

        The ΔD that cancels the eye's own defocus (docs/conventions.md, "Focusing and best
        focus"): the state's when ``focus_m`` was given (the search the accommodation used),
        otherwise searched on first use (``accommodation_d`` given:
        :meth:`vrr.optics.eye.Eye.best_focus_d` of the eye as it renders, corrected when
        ``correct``; a few seconds, cached per eye and pupil). 0 for an aberration-free eye,
        without a search.
        """
        if self.state.best_focus_d is not None:
            return float(self.state.best_focus_d)
        if self._best_focus is None:
            self._best_focus = (0.0 if self.eye.is_aberration_free
                                else float(self.eye.best_focus_d(self.state.pupil_mm)))
        return self._best_focus

    def blur_diameter_rad(self, defocus_d) -> np.ndarray:
        """Angular diameter of the eye's defocus blur, ``pupil·|ΔD − best_focus|``, radians.

        ``ΔD = A − 1/z`` (D, any shape; NaN gives NaN, ±inf gives inf) is what the scene adds;
        the eye's own defocus adds to it, so the blur vanishes where ΔD equals
        :attr:`best_focus_d`, where the eye's PSF (its kernels, its rays: the full coefficients)
        is sharpest. The first-order geometric size of that effective defocus: the eye's
        higher-order aberrations and chromatic defocus are not counted (Rokita's isotropic blur
        has no shape to give them).

        Why the best focus and not the second-order refraction M: the kernels other methods use
        are sharpest at the best focus, and with spherical aberration M lies elsewhere (the −3 D
        myope at 4 mm: M = −2.75 D, best focus −2.86 D); and the same eye gives the same blur
        whether its accommodation was found from ``focus_m`` or given as ``accommodation_d``.
        """
        d = np.asarray(defocus_d, dtype=np.float64)
        return self.aperture_mm * 1e-3 * np.abs(d - self.best_focus_d)

    def light(self, channels: int):
        """``(EyeState, Light)`` for a scene of ``channels`` channels (1 or 3)."""
        key = 1 if channels == 1 else 3
        if key not in self._lights:
            opts = dict(self._options)
            opts.update(focus_m=None, accommodation_d=self.state.accommodation_d)
            _, state, light = prepare_eye(self.source_eye, channels=key, **opts)
            state.best_focus_d, state.focus_m = self.state.best_focus_d, self.state.focus_m
            self._lights[key] = (state, light)
        return self._lights[key]

    def shared_kernel(self, channels: int) -> bool:
        return bool(self.light(channels)[1].shared)

    def explain(self, explain: Callable | None, *, channels: int = 3) -> None:
        """Give ``explain`` the eye, its focus and the notes (the first lines of ``--explain``)."""
        if explain is not None:
            explain_eye(explain, self.eye, self.light(channels)[0])

    def describe(self) -> str:
        return (f"optics: eye {self.eye.name or 'aberration-free'} ({self.eye.side_label}), pupil "
                f"{self.state.pupil_mm:g} mm, accommodation A = {self.state.accommodation_d:.3f} D")

    def _bank(self, pitch: float, channels: int):
        key = (pitch, 1 if channels == 1 else 3)
        if key not in self._banks:
            _, light = self.light(channels)
            self._banks[key] = KernelBank(
                self.eye, pupil_mm=self.state.pupil_mm, pixel_arcmin=pitch / ARCMIN,
                weights=light.weights, wavelengths_nm=light.wavelengths_nm, lca=self.lca,
                keep_tilt=self.keep_tilt, sce=self.sce, max_memory_bytes=self.max_memory_bytes,
                workers=self.workers)
        return self._banks[key]

    def kernel_bank(self, pixel_pitch_rad, *, channels: int):
        """The :class:`vrr.optics.psf.KernelBank` serving ``channels`` at ``pixel_pitch_rad``."""
        return self._bank(number(pixel_pitch_rad, "pixel_pitch_rad", "radians"), channels)

    def use_kernel_bank(self, bank, *, pixel_pitch_rad, channels: int) -> None:
        """Serve ``channels``-channel scenes at ``pixel_pitch_rad`` (rad) from ``bank``.

        ``bank``: a :class:`~vrr.optics.psf.KernelBank` kept from an earlier render (another
        scene, another focus: kernels depend on the slice's ΔD, not on the accommodation) or a
        :class:`~vrr.optics.bank_cache.StoredKernelBank`; its kernels are reused. Refused
        (:class:`~vrr.errors.VrrInputError`) when it was made for another eye, pupil, pitch,
        light or precision than this optics would use: its kernels would be wrong here.
        """
        from vrr.optics.bank_cache import bank_identity

        pitch = number(pixel_pitch_rad, "pixel_pitch_rad", "radians")
        own = KernelBank(
            self.eye, pupil_mm=self.state.pupil_mm, pixel_arcmin=pitch / ARCMIN,
            weights=self.light(channels)[1].weights,
            wavelengths_nm=self.light(channels)[1].wavelengths_nm, lca=self.lca,
            keep_tilt=self.keep_tilt, sce=self.sce)
        own.precision = getattr(bank, "precision", own.precision)
        try:
            theirs = bank_identity(bank)
        except AttributeError:
            raise VrrInputError(f"`kernel_bank` must be a vrr.KernelBank; got "
                                f"{type(bank).__name__}") from None
        mine = bank_identity(own)
        wrong = sorted(k for k in mine if mine[k] != theirs.get(k))
        if wrong:
            raise VrrInputError(
                f"`kernel_bank` was made for other {', '.join(wrong)} than this eye's render "
                f"(eye, pupil, pixel pitch, wavelengths and their weights must match); make it "
                f"with this optics: EyeOptics.kernel_bank(pixel_pitch_rad, channels=...)")
        self._banks[(pitch, 1 if channels == 1 else 3)] = bank

    def kernel(self, defocus_d, *, pixel_pitch_rad, channel=None) -> np.ndarray:
        """The eye's patient-view PSF at defocus ``defocus_d`` (D), pixel-integrated, float32.

        ``channel`` 0, 1, 2: that sRGB channel's PSF; None: the one kernel of a shared render
        (monochromatic, or luminance-weighted V(λ) as for a one-channel scene).
        """
        d = finite(defocus_d, "defocus_d", "diopters")
        pitch = number(pixel_pitch_rad, "pixel_pitch_rad", "radians")
        if channel is None:
            return self._bank(pitch, 1)(d, None)
        if not (isinstance(channel, int | np.integer) and 0 <= channel < 3):
            raise VrrInputError(f"`channel` must be 0, 1, 2 or None; got {channel!r}")
        bank = self._bank(pitch, 3)
        return bank(d, 0 if self.shared_kernel(3) else int(channel))

    def kernel_for(self, pixel_pitch_rad, *, channels: int = 3) -> Callable:
        """``kernel_for(slice_defocus_d, channel)`` for ``render_slices``: the bank itself."""
        return self.kernel_bank(pixel_pitch_rad, channels=channels)

    def rays(self, n: int, *, channels: int, seed: int = 0, n_wavelengths: int = 1) -> Rays:
        """n pupil points (× ``n_wavelengths`` wavelengths per channel) of this eye
        (:func:`vrr.optics.pupil.eye_rays`): its wavefront slope, each ray's wavelength drawn from
        the channel's spectral weights, its chromatic defocus and Stiles–Crawford weight."""
        _, light = self.light(channels)
        p = self.state.pupil_mm
        c = self.eye.coefficients_for(p, wavelength_nm=self.eye.wavelength_nm, lca=False,
                                      keep_tilt=self.keep_tilt)
        weights = np.broadcast_to(light.weights, (channels, light.wavelengths_nm.size))
        return eye_rays(c, pupil_mm=p, data_wavelength_nm=self.eye.wavelength_nm,
                        wavelengths_nm=light.wavelengths_nm, weights=weights, n=n,
                        n_wavelengths=n_wavelengths, seed=seed, lca=self.lca, sce=self.sce)

#: The keyword options that describe an eye and build its EyeOptics: what ``vrr.simulate`` and
#: ``vrr.see_through`` take beside the eye (docs/conventions.md, sections 7–11).
EYE_OPTIONS = ("pupil_mm", "focus_m", "accommodation_d", "age_years", "accommodation_max_d",
               "monochromatic_nm", "lca", "keep_tilt", "correct", "sce")


def check_eye_options(options: dict, *, caller: str) -> None:
    """Refuse keywords that are not :data:`EYE_OPTIONS`, naming ``caller`` (e.g. 'simulate')."""
    unknown = sorted(set(options) - set(EYE_OPTIONS))
    if unknown:
        raise VrrInputError(f"{caller} takes no option {', '.join(map(repr, unknown))}")


def as_eye_optics(eye, options: dict, *, caller: str, **settings) -> EyeOptics:
    """The EyeOptics a renderer uses: ``eye`` itself when it is one (then no ``options``), else
    ``EyeOptics(eye, **settings, **options)`` with ``options`` the user's :data:`EYE_OPTIONS`
    (``pupil_mm``, mm, required) and ``settings`` what the caller sets itself."""
    check_eye_options(options, caller=caller)
    if isinstance(eye, EyeOptics):
        if options:
            raise VrrInputError(f"{', '.join(map(repr, sorted(options)))}: an EyeOptics already "
                                "holds the eye's options; give them to EyeOptics")
        return eye
    if eye is not None and not isinstance(eye, Eye):
        raise VrrInputError(f"`eye` must be a vrr.Eye, a vrr.EyeOptics or None; got "
                            f"{type(eye).__name__}")
    if "pupil_mm" not in options:
        raise VrrInputError("`pupil_mm` is required: the pupil diameter, mm")
    return EyeOptics(eye, **settings, **options)


__all__ = ["EyeOptics", "Light", "prepare_eye", "explain_eye", "EYE_OPTIONS",
           "check_eye_options", "as_eye_optics"]
