"""The numbers behind a patient report: refraction to the clinic's 0.25 D steps, wavefront maps,
a through-focus PSF strip, the radial MTF against the diffraction limit, and a letter chart as
the eye sees it (vrr.simulate), uncorrected and with its best sphero-cylindrical correction.

Units: D, µm, mm, arcmin, cycles/degree (c/deg). No plotting here (vrr.report.page draws).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from vrr.methods.quality import preset
from vrr.methods.slices import simulate
from vrr.optics.eye import Eye
from vrr.optics.eye_optics import EyeOptics
from vrr.optics.psf import psf
from vrr.report.optotypes import LetterChart, letter_chart
from vrr.scenes.scene import scene_from_arrays
from vrr.wavefront.zernike import ansi_j_to_nm, wavefront

#: Added defocus of the through-focus strip, D, re the eye's best focus.
STRIP_DEFOCUS_D = (-2.0, -1.0, 0.0, 1.0, 2.0)
#: The chart's distances, m: far (6 m) and reading (40 cm).
CHART_DISTANCES_M = (6.0, 0.4)
#: The chart's simulation preset (docs/accuracy.md: three wavelengths per channel; the chart is
#: flat, so its slice step does not matter) and its wavelengths per channel.
CHART_QUALITY = "standard"
CHART_WAVELENGTHS = preset(CHART_QUALITY).wavelengths_per_channel
#: Modulation the eye must pass at a letter's stroke frequency for the letter to be resolvable
#: (an optical criterion; the retina and brain usually stop near logMAR −0.1 to 0).
MTF_THRESHOLD = 0.1

#: One-line meanings of the figures, for a reader who does not know optics.
MEANINGS = {
    "M": "spherical equivalent: the average focusing error (negative: short-sighted, far things "
         "blur; positive: long-sighted)",
    "J0": "astigmatism with its axes horizontal and vertical (positive: with-the-rule)",
    "J45": "astigmatism with its axes oblique (45° and 135°)",
    "sphere": "the sphere a spectacle prescription would hold",
    "cylinder": "the cylinder a prescription would hold (minus-cylinder form); 0: no "
                "astigmatism",
    "axis": "the cylinder's orientation, degrees (TABO: 0–180° counter-clockwise, the "
            "examiner's view)",
    "rms_um": "size of the whole wavefront error but piston and tilt (0: a perfect eye)",
    "hoa_rms_um": "the part of it glasses cannot correct (third order and above)",
    "strehl": "peak brightness of a point's image against a perfect eye's, as measured "
              "(1: perfect; below 0.8 the eye is not diffraction-limited)",
    "best_focus_d": "the defocus that gives the sharpest image (the refraction by image quality)",
}


def clinic_step(value, step=0.25) -> float:
    """``value`` rounded to the nearest clinic step (0.25 D), halves away from zero."""
    q = abs(value) / step
    return math.copysign(math.floor(q + 0.5) * step, value) + 0.0


@dataclass
class ChartView:
    """The chart seen at ``distance_m``, uncorrected or corrected: the image (reflectance in
    linear light, H × W), each line's contrast, the eye's accommodation (D) and the optical
    acuity limit (logMAR) predicted from the MTF."""

    distance_m: float
    corrected: bool
    image: np.ndarray
    contrast: list
    accommodation_d: float
    residual_defocus_d: float
    predicted_logmar: float | None
    notes: list = field(default_factory=list)

    @property
    def label(self) -> str:
        where = "6 m" if self.distance_m >= 1 else f"{self.distance_m * 100:g} cm"
        how = "best sphero-cylindrical correction" if self.corrected else "uncorrected"
        return f"{where}, {how}"


@dataclass
class ClinicalFigures:
    """Everything a report shows, with its units (see the module docstring)."""

    eye: Eye
    pupil_mm: float
    age_years: float | None
    summary: dict
    wavelength_nm: float
    maps_um: dict  # 'total', 'higher_order': (N, N) µm over the pupil, NaN outside
    map_extent_mm: float
    strip: list  # (ΔD re best focus, PSF N × N)
    strip_pixel_arcmin: float
    mtf_cpd: np.ndarray
    mtf: dict  # curve name -> radial MTF over mtf_cpd
    chart: LetterChart
    views: list
    notes: list = field(default_factory=list)


def wavefront_maps(eye: Eye, pupil_mm: float, n: int = 161) -> tuple[dict, float]:
    """Total (piston, tilt removed) and higher-order (n ≥ 3) wavefront maps, µm, over the pupil,
    row 0 at the top (+y), column 0 at −x (docs/conventions.md §3); NaN outside."""
    c = np.array(eye.at_pupil(pupil_mm).coefficients_um)
    c[:3] = 0.0
    order = np.atleast_1d(ansi_j_to_nm(np.arange(c.size))[0])
    ho = np.where(order >= 3, c, 0.0)
    u = np.linspace(-1, 1, n)
    x, y = np.meshgrid(u, u[::-1])
    inside = x**2 + y**2 <= 1
    maps = {}
    for name, coeffs in (("total", c), ("higher_order", ho)):
        w = np.full(x.shape, np.nan)
        w[inside] = wavefront(coeffs, x[inside], y[inside])
        maps[name] = w
    return maps, pupil_mm / 2


def radial_mtf(kernel, pixel_arcmin, frequencies_cpd) -> np.ndarray:
    """The MTF of a PSF (point samples) averaged over orientation, at ``frequencies_cpd``."""
    k = np.asarray(kernel, dtype=np.float64)
    otf = np.abs(np.fft.fftshift(np.fft.fft2(np.fft.ifftshift(k / k.sum()))))
    n = k.shape[0]
    f = np.fft.fftshift(np.fft.fftfreq(n, d=pixel_arcmin / 60.0))  # c/deg
    fx, fy = np.meshgrid(f, f)
    radius = np.hypot(fx, fy).ravel()
    step = f[1] - f[0]
    bins = np.round(radius / step).astype(int)
    sums = np.bincount(bins, otf.ravel())
    counts = np.bincount(bins)
    profile = sums / np.maximum(counts, 1)
    return np.interp(frequencies_cpd, np.arange(profile.size) * step, profile)


def diffraction_mtf(frequencies_cpd, *, pupil_mm, wavelength_nm) -> np.ndarray:
    """The MTF of an aberration-free circular pupil: (2/π)(acos ν − ν√(1 − ν²)), ν = f/f_c,
    f_c = D/λ (rad⁻¹) in c/deg."""
    cutoff = (pupil_mm * 1e-3) / (wavelength_nm * 1e-9) * math.pi / 180
    nu = np.clip(np.asarray(frequencies_cpd, dtype=float) / cutoff, 0, 1)
    return (2 / math.pi) * (np.arccos(nu) - nu * np.sqrt(1 - nu**2))


def predicted_logmar(frequencies_cpd, mtf, logmar_lines) -> float | None:
    """The finest chart line whose stroke frequency (30/MAR c/deg, MAR = 10^logMAR arcmin) lies
    below the first frequency where the MTF falls under :data:`MTF_THRESHOLD`; None when even
    the top line does not."""
    below = np.flatnonzero(np.asarray(mtf) < MTF_THRESHOLD)
    limit = frequencies_cpd[below[0]] if below.size else math.inf
    seen = [v for v in logmar_lines if 30 / 10**v < limit]
    return min(seen) if seen else None


def _mtf_psf(eye, pupil_mm, wavelength_nm, defocus_d):
    return psf(eye, pupil_mm=pupil_mm, wavelength_nm=wavelength_nm, pixel_arcmin=0.25, size=256,
               defocus_d=defocus_d, integrate=False)


def clinical_figures(eye: Eye, *, pupil_mm, age_years=None, chart_pixel_arcmin=0.5,
                     explain=None) -> ClinicalFigures:
    """Compute every figure of the report for ``eye`` at ``pupil_mm`` (mm) and ``age_years``.

    Monochromatic figures (PSFs, MTF, Strehl) are at the eye data's wavelength; the chart is
    simulated polychromatically (a grey chart: the luminance-weighted spectrum, with the eye's
    chromatic aberration) by :func:`vrr.simulate` with the ``standard`` preset.
    """
    age = eye.age_years if age_years is None else age_years
    summary = eye.summary(pupil_mm)
    wl = eye.wavelength_nm
    notes = []
    maps, half = wavefront_maps(eye, pupil_mm)
    best = summary["best_focus_d"]
    strip = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for d in STRIP_DEFOCUS_D:
            strip.append((d, psf(eye, pupil_mm=pupil_mm, wavelength_nm=wl, pixel_arcmin=1.0,
                                 size=101, defocus_d=best + d)))
    if caught:
        notes.append("through-focus PSFs: " + "; ".join(sorted({str(w.message).split(";")[0]
                                                               for w in caught})))
    freqs = np.linspace(0, 60, 241)
    corrected = eye.corrected()
    mtf = {
        "uncorrected, distant object, relaxed": radial_mtf(_mtf_psf(eye, pupil_mm, wl, 0.0),
                                                          0.25, freqs),
        "best sphero-cylindrical correction": radial_mtf(
            _mtf_psf(corrected, pupil_mm, wl, 0.0), 0.25, freqs),
        "diffraction limit": diffraction_mtf(freqs, pupil_mm=pupil_mm, wavelength_nm=wl),
    }
    chart = letter_chart(pixel_arcmin=chart_pixel_arcmin)
    views = []
    for distance in CHART_DISTANCES_M:
        for corr in (False, True):
            scene = scene_from_arrays(chart.reflectance[:, :, None],
                                      np.full(chart.reflectance.shape, distance, np.float32),
                                      fov_deg=chart.fov_deg)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                optics = EyeOptics(eye, pupil_mm=pupil_mm, focus_m=distance, age_years=age,
                                   correct=corr, wavelengths_per_channel=CHART_WAVELENGTHS)
                image = simulate(scene, optics, quality=CHART_QUALITY)[:, :, 0]
            acc = optics.state.accommodation_d
            residual = acc - 1 / distance
            kernel = _mtf_psf(corrected if corr else eye, pupil_mm, wl, residual)
            limit = predicted_logmar(freqs, radial_mtf(kernel, 0.25, freqs),
                                     [line.logmar for line in chart.lines])
            view = ChartView(distance, corr, image, chart.line_contrast(image), acc, residual,
                             limit, sorted({" ".join(str(w.message).split()) for w in caught}))
            views.append(view)
            if explain:
                explain(f"chart {view.label}: accommodation {acc:.2f} D, residual defocus "
                        f"{residual:+.2f} D, predicted limit logMAR {limit}")
    return ClinicalFigures(eye, float(pupil_mm), age, summary, wl, maps, half, strip, 1.0,
                           freqs, mtf, chart, views, notes)


__all__ = ["STRIP_DEFOCUS_D", "CHART_DISTANCES_M", "MTF_THRESHOLD", "MEANINGS", "clinic_step",
           "ChartView", "ClinicalFigures", "wavefront_maps", "radial_mtf", "diffraction_mtf",
           "predicted_logmar", "clinical_figures"]
