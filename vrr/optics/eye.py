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

import numpy as np

from vrr.checks import MAX_COEFFICIENT_UM
from vrr.checks import number as check_number
from vrr.errors import VrrInputError
from vrr.optics.chromatic import lca_defocus_d
from vrr.optics.focus import (
    DEFAULT_ACCOMMODATION_MAX_D,
    accommodation_amplitude_d,
    best_focus,
    defocus_coefficient_um,
    power_vector,
    strehl_ratio,
)
from vrr.optics.stiles_crawford import sce_rho
from vrr.wavefront.coefficients import SIDES, read_coefficients
from vrr.wavefront.zernike import (
    ansi_j_to_nm,
    mirror_x,
    rescale_pupil,
)

#: Data wavelength of the aberration-free eye, nm.
ABERRATION_FREE_WAVELENGTH_NM = 555.0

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
        big = np.flatnonzero(np.abs(c) > MAX_COEFFICIENT_UM)
        if big.size:
            raise VrrInputError(
                f"{self._label()}coefficient j = {big[0]} is {c[big[0]]:g} µm, beyond "
                f"{MAX_COEFFICIENT_UM:g} µm (10 mm of wavefront): no eye has that; check the "
                "file's units (µm, not nm or waves)")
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

    @classmethod
    def from_fit(cls, result, *, wavelength_nm=None, side=None) -> Eye:
        """The eye a :class:`vrr.wavefront.fit.FitResult` describes (needs a wavelength, nm).

        Its side is the measurement's (None, "side unknown", when not recorded); ``side`` puts
        the eye in that side's orientation (:meth:`as_side`: mirrored from the other recorded
        side, labelled when unknown).
        """
        wl = result.wavelength_nm if wavelength_nm is None else wavelength_nm
        if wl is None:
            raise VrrInputError(f"{result.source or 'fit'}: the measurement does not say its "
                                "wavelength; pass wavelength_nm (--wavelength-nm)")
        eye = cls(result.coefficients_um, result.pupil_mm, wl, result.side, name=result.source,
                  meta=dict(result.meta))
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
        p = self.pupil_mm if pupil_mm is None else check_number(pupil_mm, "pupil_mm", "mm")
        if math.isinf(p):
            raise VrrInputError("`pupil_mm` is required for an aberration-free eye")
        return self.at_pupil(p).coefficients_um, p

    def refraction(self, pupil_mm=None, *, paraxial=False) -> dict:
        """Refraction (D): M, J0, J45 and minus-cylinder sphere, cylinder, axis (degrees, (0, 180]).

        Second order (``M = −4√3·c₂⁰/r²``, ``J0 = −2√6·c₂²/r²``, ``J45 = −2√6·c₂⁻²/r²``) or paraxial
        (the ρ² curvature of all radial orders) over ``pupil_mm`` (default: measured pupil).
        """
        c, p = self._coeffs_at(pupil_mm)
        return power_vector(c, p, paraxial)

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


