"""The Eye: measured Zernike coefficients at a pupil and wavelength, and what follows from them.

An :class:`Eye` holds OSA coefficients (µm) over the pupil diameter they were measured on and the
wavelength they refer to, with its side (OD/OS, or None when the file does not record it: "side
unknown"; such an eye is never mirrored, only labelled). From them: coefficients at any smaller
pupil (exact rescaling), refraction (second-order and paraxial), RMS, Strehl ratio, best focus by
a through-focus search, accommodation, correction, and PSFs at any wavelength with the eye's
longitudinal chromatic aberration. Conventions are those of the README (ANSI Z80.28 / ISO 24157).

Focusing (``focus_m``): the eye accommodates ``A = clamp(best_focus_d + 1/M, 0, amplitude)``; an
object at z then adds the defocus ``ΔD = A − 1/z`` (positive = myopic blur). The amplitude of
accommodation follows Hofstetter's average ``18.5 − 0.3·age`` D when an age is known.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np
import scipy.fft as sfft
from scipy.optimize import minimize_scalar

from .chromatic import lca_defocus_d
from .errors import VrrInputError
from .psf import psf_from_coefficients
from .stiles_crawford import sce_rho
from .zernike import (
    ansi_j_to_nm,
    mirror_x,
    normalisation,
    rescale_pupil,
    rho2_coefficient,
    wavefront_grid,
)

#: Data wavelength of the aberration-free eye, nm.
ABERRATION_FREE_WAVELENGTH_NM = 555.0

#: Default amplitude of accommodation when no age is given, D.
DEFAULT_ACCOMMODATION_MAX_D = 10.0

SIDES = ("OD", "OS")


def accommodation_amplitude_d(age_years) -> float:
    """Hofstetter's average amplitude of accommodation, ``max(0, 18.5 − 0.3·age)`` D.

    Parameters
    ----------
    age_years : float
        Age, years (0–120).
    """
    a = float(age_years)
    if not (math.isfinite(a) and 0 <= a <= 120):
        raise VrrInputError(f"`age` must be between 0 and 120 years; got {age_years}")
    return max(0.0, 18.5 - 0.3 * a)


def defocus_coefficient_um(defocus_d, pupil_mm):
    """c₂⁰ (µm) of a defocus ΔD (D) over a pupil of diameter ``pupil_mm``: ΔD·r²/(4√3)."""
    r = pupil_mm / 2.0
    return defocus_d * r * r / (4.0 * math.sqrt(3.0))


def _refraction_from(c, pupil_mm, paraxial):
    """Power vector (M, J0, J45) and minus-cylinder sphere/cylinder/axis, D (corneal plane)."""
    r2 = (pupil_mm / 2.0) ** 2
    M = J0 = J45 = 0.0
    for j, cj in enumerate(c):
        if cj == 0:
            continue
        n, m = ansi_j_to_nm(j)
        if n < 2 or abs(m) not in (0, 2) or (not paraxial and n != 2):
            continue
        # Curvature at the pupil centre: the ρ² term of the mode, N·(ρ² coefficient)·c/r².
        # (M = −4√3·c₂⁰/r², J0 = −2√6·c₂²/r²: both −2·N·(ρ² coefficient)·c/r².)
        k = -2.0 * float(normalisation(n, m)) * rho2_coefficient(n, m) * cj / r2
        if m == 0:
            M += k
        elif m == 2:
            J0 += k
        else:
            J45 += k
    # J0 = −(C/2)cos 2α, J45 = −(C/2)sin 2α with C ≤ 0 (minus cylinder).
    half = math.hypot(J0, J45)
    cyl = -2.0 * half
    sphere = M - cyl / 2.0
    if half < 1e-12:
        axis = 180.0
    else:
        axis = math.degrees(0.5 * math.atan2(J45, J0)) % 180.0
        if axis <= 1e-9:
            axis = 180.0
    return {"M": float(M), "J0": float(J0), "J45": float(J45), "sphere": float(sphere),
            "cylinder": float(cyl), "axis": float(axis)}


@dataclass(frozen=True, repr=False)
class Eye:
    """An eye's measured aberrations.

    Parameters
    ----------
    coefficients_um : array_like
        OSA/ANSI Zernike coefficients, µm, j from 0, over the measured pupil.
    pupil_mm : float
        Diameter of the pupil the coefficients were measured over, mm. ``math.inf`` for an
        aberration-free eye (any pupil).
    wavelength_nm : float
        Wavelength λ0 the coefficients refer to, nm (the eye is in the state measured there;
        chromatic aberration is relative to it).
    side : {'OD', 'OS'} or None
        Right or left eye (same examiner's axes for both); None when not recorded ("side
        unknown": ISETBio's eyes, bare lists). An eye of unknown side is never mirrored:
        :meth:`as_side` labels it.
    name : str
        A label (file name, case name).
    age_years : float, optional
        Age, years, when known (sets the amplitude of accommodation).
    """

    coefficients_um: np.ndarray
    pupil_mm: float
    wavelength_nm: float = 550.0
    side: str | None = "OD"
    name: str = ""
    age_years: float | None = None
    meta: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        c = np.array(self.coefficients_um, dtype=float).ravel()
        if c.size == 0:
            c = np.zeros(1)
        if not np.all(np.isfinite(c)):
            raise VrrInputError(
                f"{self._label()}coefficients must be finite µm values; got NaN/inf")
        c.setflags(write=False)
        object.__setattr__(self, "coefficients_um", c)
        p = float(self.pupil_mm)
        if not (p > 0) or math.isnan(p):
            raise VrrInputError(f"{self._label()}`pupil_mm` must be a positive diameter in mm; "
                                f"got {self.pupil_mm}")
        object.__setattr__(self, "pupil_mm", p)
        w = float(self.wavelength_nm)
        if not (math.isfinite(w) and 300 <= w <= 1100):
            raise VrrInputError(f"{self._label()}`wavelength_nm` must be within 300–1100 nm; "
                                f"got {self.wavelength_nm}")
        object.__setattr__(self, "wavelength_nm", w)
        if self.side is not None:
            side = str(self.side).upper()
            if side not in SIDES:
                raise VrrInputError(f"{self._label()}`side` must be OD, OS or None (unknown); "
                                    f"got {self.side!r}")
            object.__setattr__(self, "side", side)
        if self.age_years is not None:
            accommodation_amplitude_d(self.age_years)

    def _label(self):
        return f"{self.name}: " if self.name else ""

    @property
    def side_label(self) -> str:
        """'OD', 'OS' or 'side unknown' (for display)."""
        return self.side or "side unknown"

    def __repr__(self):
        pupil = "any pupil" if math.isinf(self.pupil_mm) else f"{self.pupil_mm:g} mm"
        return (f"Eye({self.name or 'unnamed'!r}, {self.side_label}, {pupil}, "
                f"{self.wavelength_nm:g} nm, {self.coefficients_um.size} coefficient"
                + ("" if self.coefficients_um.size == 1 else "s")
                + (f", {self.age_years:g} years" if self.age_years is not None else "") + ")")

    # ---- construction -------------------------------------------------------------------------
    @classmethod
    def aberration_free(cls, *, wavelength_nm=ABERRATION_FREE_WAVELENGTH_NM,
                        name="aberration-free"):
        """A perfect eye (no aberrations at its data wavelength, 555 nm by default), any pupil."""
        return cls(np.zeros(1), math.inf, wavelength_nm, "OD", name)

    @classmethod
    def from_file(cls, path, *, pupil_mm=None, wavelength_nm=None, eye_index=None, side=None):
        """Read an eye from a coefficient file (formats: ``wavefronts/README.md``).

        ``pupil_mm`` (mm) and ``wavelength_nm`` (nm) say what a bare list was measured at and
        override what a self-describing file carries. The side is the file's (None when it
        records none); ``side`` puts the eye in that side's orientation as :meth:`as_side` does
        (mirrored from the other recorded side, labelled when the side is unknown).
        """
        from .aberrometer import read_coefficients

        rec = read_coefficients(path, eye_index=eye_index)
        pupil = pupil_mm if pupil_mm is not None else rec.pupil_mm
        wl = wavelength_nm if wavelength_nm is not None else rec.wavelength_nm
        if pupil is None:
            raise VrrInputError(f"{path}: the file does not say its pupil diameter; pass "
                                "--eye-pupil-mm (the pupil the coefficients were measured over)")
        if wl is None:
            raise VrrInputError(f"{path}: the file does not say its wavelength; pass "
                                "--eye-wavelength-nm (the wavelength the coefficients refer to)")
        eye = cls(rec.coefficients_um, pupil, wl, rec.side, name=str(path),
                  age_years=rec.age_years, meta=dict(rec.meta))
        return eye if side is None else eye.as_side(side)

    # ---- transformations ----------------------------------------------------------------------
    @property
    def is_aberration_free(self) -> bool:
        return not np.any(self.coefficients_um)

    def mirrored(self) -> Eye:
        """The same eye data mirrored left/right, labelled as the other side (OD ↔ OS).

        An eye of unknown side has its data mirrored and its side left unknown (there is no
        "other side" to name); :meth:`as_side` never mirrors such an eye.
        """
        other = None if self.side is None else "OS" if self.side == "OD" else "OD"
        return replace(self, coefficients_um=mirror_x(self.coefficients_um), side=other)

    def as_side(self, side) -> Eye:
        """This eye in ``side``'s orientation: mirrored when it is the other (recorded) side;
        an eye of unknown side is taken as ``side`` and only labelled (its data unchanged)."""
        side = str(side).upper()
        if side not in SIDES:
            raise VrrInputError(f"`side` must be OD or OS; got {side!r}")
        if self.side is None:
            return replace(self, side=side)
        return self if side == self.side else self.mirrored()

    def at_pupil(self, pupil_mm) -> Eye:
        """The same eye with coefficients over a smaller pupil (mm); larger is an error."""
        p = float(pupil_mm)
        if not (math.isfinite(p) and p > 0):
            raise VrrInputError(f"`pupil_mm` must be a positive diameter in mm; got {pupil_mm}")
        if self.is_aberration_free:
            return replace(self, pupil_mm=p)
        if p > self.pupil_mm * (1 + 1e-12):
            raise VrrInputError(
                f"{self._label()}`pupil_mm` must not exceed the measured pupil "
                f"({self.pupil_mm:g} mm); got {p:g} (the data do not cover a larger pupil)")
        c = rescale_pupil(self.coefficients_um, from_mm=self.pupil_mm, to_mm=p)
        return replace(self, coefficients_um=c, pupil_mm=p)

    def corrected(self) -> Eye:
        """The eye wearing its ideal sphero-cylindrical correction: j = 3, 4, 5 removed."""
        c = np.array(self.coefficients_um)
        c[3:6] = 0.0
        return replace(self, coefficients_um=c)

    def with_defocus(self, defocus_d) -> Eye:
        """The eye with ΔD (D, positive = myopic) added to its defocus at the measured pupil."""
        if self.is_aberration_free and math.isinf(self.pupil_mm):
            raise VrrInputError("an aberration-free eye has no measured pupil; rescale it first")
        c = np.zeros(max(5, self.coefficients_um.size))
        c[: self.coefficients_um.size] = self.coefficients_um
        c[4] += defocus_coefficient_um(defocus_d, self.pupil_mm)
        return replace(self, coefficients_um=c)

    def coefficients_for(self, pupil_mm, *, wavelength_nm=None, defocus_d=0.0, lca=True,
                         keep_tilt=False) -> np.ndarray:
        """Coefficients (µm) over ``pupil_mm`` that form the image at ``wavelength_nm``.

        Rescaled to the pupil, tilt (j = 1, 2) dropped unless ``keep_tilt``, defocus ΔD and (with
        ``lca``) the chromatic defocus −R(λ) re the data wavelength added to c₂⁰.
        """
        e = self.at_pupil(pupil_mm)
        c = np.zeros(max(5, e.coefficients_um.size))
        c[: e.coefficients_um.size] = e.coefficients_um
        c[0] = 0.0  # piston never matters
        if not keep_tilt:
            c[1:3] = 0.0
        wl = self.wavelength_nm if wavelength_nm is None else float(wavelength_nm)
        total = float(defocus_d) + (lca_defocus_d(wl, self.wavelength_nm) if lca else 0.0)
        c[4] += defocus_coefficient_um(total, float(pupil_mm))
        return c

    # ---- descriptions -------------------------------------------------------------------------
    def _coeffs_at(self, pupil_mm):
        p = self.pupil_mm if pupil_mm is None else pupil_mm
        if math.isinf(p):
            raise VrrInputError("`pupil_mm` is required for an aberration-free eye")
        return self.at_pupil(p).coefficients_um, p

    def refraction(self, pupil_mm=None, *, paraxial=False) -> dict:
        """Refraction (D): M, J0, J45 and minus-cylinder sphere, cylinder, axis (degrees, (0, 180]).

        Second order (``M = −4√3·c₂⁰/r²``, ``J0 = −2√6·c₂²/r²``, ``J45 = −2√6·c₂⁻²/r²``) or paraxial
        (the ρ² curvature of all radial orders) over ``pupil_mm`` (default: measured pupil).
        """
        c, p = self._coeffs_at(pupil_mm)
        return _refraction_from(c, p, paraxial)

    def rms_um(self, pupil_mm=None, *, min_order=1, drop_tilt=True) -> float:
        """RMS wavefront error, µm, over ``pupil_mm``: all but piston (and tilt by default)."""
        c, _ = self._coeffs_at(pupil_mm)
        n, _m = ansi_j_to_nm(np.arange(c.size))
        keep = (np.atleast_1d(n) >= min_order)
        if drop_tilt:
            keep &= np.atleast_1d(n) != 1
        return float(np.sqrt(np.sum(c[keep] ** 2)))

    def hoa_rms_um(self, pupil_mm=None) -> float:
        """RMS of the higher-order aberrations (n ≥ 3), µm."""
        return self.rms_um(pupil_mm, min_order=3)

    def strehl(self, pupil_mm=None, *, wavelength_nm=None, defocus_d=0.0, lca=True,
               sce=False) -> float:
        """Strehl ratio: PSF peak over the aberration-free eye's (same pupil and wavelength).

        Tilt is dropped; ``defocus_d`` (D) is added; LCA applies away from the data wavelength.

        Computed from the pupil function by FFT with a zoomed search for the peak (not just the
        centre), so it stays right for asymmetric aberrations.
        """
        c, p = self._coeffs_at(pupil_mm)
        wl = self.wavelength_nm if wavelength_nm is None else wavelength_nm
        coeffs = self.coefficients_for(p, wavelength_nm=wl, defocus_d=defocus_d, lca=lca)
        rho = sce_rho(wl) if sce else None
        return strehl_ratio(coeffs, pupil_mm=p, wavelength_nm=wl, sce_rho=rho)

    def best_focus_d(self, pupil_mm=None, *, wavelength_nm=None) -> float:
        """ΔD (D) that, added to the coefficients, maximises the Strehl ratio (through focus).

        It is the eye's refraction in the best-focus sense (−3 for a −3 D myope). Evaluated at the
        data wavelength unless ``wavelength_nm`` is given (then with that wavelength's LCA).
        """
        c, p = self._coeffs_at(pupil_mm)
        wl = self.wavelength_nm if wavelength_nm is None else wavelength_nm
        base = self.coefficients_for(p, wavelength_nm=wl)
        return best_focus(base, pupil_mm=p, wavelength_nm=wl)

    def accommodation_d(self, focus_m, *, pupil_mm, amplitude_d=None) -> float:
        """Accommodation A (D) when fixating ``focus_m`` metres: clamp(best_focus + 1/M, 0, amp).

        ``amplitude_d`` defaults to Hofstetter's average for ``age_years`` when known, else 10 D.
        """
        f = float(focus_m)
        if not (f > 0) or math.isnan(f):
            raise VrrInputError(
                f"`focus_m` must be a positive distance in metres or inf; got {focus_m}")
        if amplitude_d is None:
            amplitude_d = (accommodation_amplitude_d(self.age_years) if self.age_years is not None
                           else DEFAULT_ACCOMMODATION_MAX_D)
        amplitude_d = float(amplitude_d)
        if not (math.isfinite(amplitude_d) and amplitude_d >= 0):
            raise VrrInputError(f"`accommodation_max_d` must be ≥ 0 D; got {amplitude_d}")
        bf = 0.0 if self.is_aberration_free else self.best_focus_d(pupil_mm)
        return min(max(bf + 1.0 / f, 0.0), amplitude_d)

    def psf(self, *, pupil_mm, wavelength_nm, pixel_arcmin, size, defocus_d=0.0, lca=True,
            keep_tilt=False, sce=False, view="isetbio", integrate=True, **kwargs):
        """PSF of this eye (see :func:`vrr.psf.psf_from_coefficients`): pupil mm, wavelength nm,
        pixel pitch arcmin, size pixels, defocus ΔD in D (scalar or array), LCA re the data
        wavelength unless ``lca=False``, Stiles–Crawford apodisation with ``sce``."""
        c = self.coefficients_for(pupil_mm, wavelength_nm=wavelength_nm, lca=lca,
                                  keep_tilt=keep_tilt)
        rho = sce_rho(wavelength_nm) if sce else None
        return psf_from_coefficients(c, pupil_mm=pupil_mm, wavelength_nm=wavelength_nm,
                                     pixel_arcmin=pixel_arcmin, size=size, defocus_d=defocus_d,
                                     sce_rho=rho, view=view, integrate=integrate, **kwargs)

    def summary(self, pupil_mm) -> dict:
        """What ``vrr eye --json`` prints: refraction, RMS, Strehl, best focus over ``pupil_mm``."""
        e = self.at_pupil(pupil_mm)
        return {
            "name": self.name,
            "side": self.side,  # None: side unknown
            "pupil_mm": float(pupil_mm),
            "measured_pupil_mm": None if math.isinf(self.pupil_mm) else self.pupil_mm,
            "wavelength_nm": self.wavelength_nm,
            "refraction": e.refraction(),
            "paraxial_refraction": e.refraction(paraxial=True),
            "rms_um": e.rms_um(),
            "hoa_rms_um": e.hoa_rms_um(),
            "strehl": e.strehl(),
            "best_focus_d": e.best_focus_d(),
            "age_years": self.age_years,
        }


# ---- Strehl and through-focus search on arrays -------------------------------------------------

@lru_cache(maxsize=8)
def _pupil_field(coeff_key, pupil_mm, sce_rho, n_across):
    """Amplitude, wavefront (µm) and r² (mm²) on an n × n pupil grid (row 0 = +y), cached."""
    c = np.frombuffer(coeff_key, dtype=float)
    r = pupil_mm / 2.0
    t = (np.arange(n_across) - (n_across - 1) / 2.0) / (n_across / 2.0)
    X, Y = np.meshgrid(t, -t)
    inside = X * X + Y * Y <= 1.0
    amp = inside.astype(float)
    if sce_rho is not None:
        amp *= 10.0 ** (-0.5 * sce_rho * (X * X + Y * Y) * r * r)
    W = np.where(inside, wavefront_grid(c, t, -t), 0.0)
    r2 = (X * X + Y * Y) * r * r * inside
    for a in (amp, W, r2):
        a.setflags(write=False)
    return amp, W, r2


def _samples_across(coefficients_um, pupil_mm, wavelength_nm, extra_defocus=0.0, cap=512):
    from .psf import geometric_half_width_mrad

    g = geometric_half_width_mrad(coefficients_um, pupil_mm=pupil_mm, defocus_d=extra_defocus)
    # phase step < π/2 between samples at the steepest point: dx < λ/(4 g)
    need = 4.0 * g * pupil_mm / (wavelength_nm * 1e-3)
    return int(min(cap, max(96, math.ceil(need))))


def _peak(amp, phase_um, wavelength_nm, n, candidates=8):
    """Peak of |DFT(pupil)|² normalised by (Σ amp)².

    FFT on a 2× padded grid, then each of the ``candidates`` brightest coarse samples is refined by
    small matrix DFTs zooming in four times (a speckled PSF has several near-equal maxima).
    """
    lam = wavelength_nm * 1e-3
    U0 = amp * np.exp(-2j * np.pi * phase_um / lam)
    pad = sfft.next_fast_len(2 * n)
    F = sfft.fft2(U0, s=(pad, pad), workers=-1)
    inten = (F.real**2 + F.imag**2).ravel()
    top = np.argpartition(inten, -candidates)[-candidates:]
    freqs = np.fft.fftfreq(pad)
    idx = np.arange(n)
    best = float(inten[top].max())
    for k in top:
        u, v = freqs[k // pad], freqs[k % pad]
        here = inten[k]
        step = 1.0 / pad
        for _ in range(4):
            off = np.linspace(-step, step, 9)
            Er = np.exp(-2j * np.pi * np.outer(u + off, idx))
            Ec = np.exp(-2j * np.pi * np.outer(v + off, idx))
            Z = np.abs(Er @ U0 @ Ec.T) ** 2
            a, b = np.unravel_index(np.argmax(Z), Z.shape)
            if Z[a, b] >= here:
                here = Z[a, b]
                u, v = u + off[a], v + off[b]
            step /= 4.0
        best = max(best, float(here))
    return best / float(amp.sum()) ** 2


def strehl_ratio(coefficients_um, *, pupil_mm, wavelength_nm, defocus_d=0.0, sce_rho=None,
                 _max_samples=512, _candidates=8):
    """Strehl ratio of a pupil: max of the PSF over the aberration-free PSF's peak.

    Parameters
    ----------
    coefficients_um : array_like
        OSA coefficients over the pupil, µm (tilt is kept if present: it only moves the peak).
    pupil_mm : float
        Pupil diameter, mm.
    wavelength_nm : float
        Wavelength, nm.
    defocus_d : float
        Added defocus, D.
    sce_rho : float, optional
        Stiles–Crawford ρ, mm⁻² (both PSFs apodised alike).

    Returns
    -------
    float
        In (0, 1].
    """
    c = np.ascontiguousarray(coefficients_um, dtype=float)
    n = _samples_across(c, pupil_mm, wavelength_nm, defocus_d, _max_samples)
    amp, W, r2 = _pupil_field(c.tobytes(), float(pupil_mm), sce_rho, n)
    return min(1.0, _peak(amp, W + 0.5 * defocus_d * r2, wavelength_nm, n, _candidates))


def best_focus(coefficients_um, *, pupil_mm, wavelength_nm, sce_rho=None):
    """The defocus ΔD (D) that maximises the Strehl ratio of the pupil.

    Scans ΔD around the second-order and paraxial refractions (widened by the defocus equivalent
    of the higher-order RMS) in steps of half the depth of focus (λ/14 RMS, Maréchal) or finer than
    1/150 of the range, with a coarse pupil sampling; then refines the best step with a bounded
    Brent search at full sampling.
    """
    c = np.ascontiguousarray(coefficients_um, dtype=float)
    return _best_focus(c.tobytes(), float(pupil_mm), float(wavelength_nm), sce_rho)


@lru_cache(maxsize=64)
def _best_focus(coeff_key, pupil_mm, wavelength_nm, sce_rho):
    # cached: a simulation and its explanation ask for the same eye's best focus more than once
    c = np.frombuffer(coeff_key, dtype=float)
    if not np.any(c[3:] if c.size > 3 else c[:0]):
        return 0.0
    m2 = _refraction_from(c, pupil_mm, False)["M"]
    mp = _refraction_from(c, pupil_mm, True)["M"]
    r2 = (pupil_mm / 2.0) ** 2
    n, _m = ansi_j_to_nm(np.arange(c.size))
    hoa = float(np.sqrt(np.sum(c[np.atleast_1d(n) >= 3] ** 2)))
    margin = max(0.75, 2.0 * 4.0 * math.sqrt(3.0) * hoa / r2)
    lo = min(m2, mp) - margin
    hi = max(m2, mp) + margin
    dof = 4.0 * math.sqrt(3.0) * (wavelength_nm * 1e-3 / 14.0) / r2
    step = max(min(0.05, 0.5 * dof), (hi - lo) / 150.0)
    grid = np.arange(lo, hi + step / 2, step)

    def s(d, cap):
        return strehl_ratio(c, pupil_mm=pupil_mm, wavelength_nm=wavelength_nm, defocus_d=d,
                            sce_rho=sce_rho, _max_samples=cap, _candidates=3)

    vals = np.array([s(d, 128) for d in grid])
    i = int(np.argmax(vals))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    res = minimize_scalar(lambda d: -s(d, 256), bounds=(a, b), method="bounded",
                          options={"xatol": 1e-4})
    return float(res.x)
