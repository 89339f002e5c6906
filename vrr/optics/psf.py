"""PSFs of an aberrated pupil on the requested pixel grid (long: PSFs and banks share one plan).

Recipe (ISETBio's ``wvfComputePSF``, see the README): pupil function ``P = A·exp(−2πi·W/λ)``
sampled with row 0 = +y, PSF = |forward DFT of P|², array centre at pixel ``(N//2, N//2)``. So a
positive x-tilt (j = 2) moves the PSF towards smaller column index and a positive y-tilt (j = 1)
towards larger row index. ``view='patient'`` reverses the rows: that is the kernel that blurs an
image as the patient sees it (column 0 on the patient's left, row 0 at the top).

How the grid is reached without interpolation. The pupil sample spacing ``dx`` is chosen so that
the PSF's period ``λ/dx`` is a whole number ``L ≥ N`` of output pixels (the aliasing rule: the
period covers the field). Then the DFT of the pupil lands exactly on the pixel centres, and

- *point-sampled* PSFs are one L×L FFT of the pupil folded onto L×L;
- *pixel-integrated* PSFs (the default: each pixel holds the energy over its area, so the kernel
  convolves an image at that pixel pitch) come from the intensity on a q-times finer grid whose
  spectrum holds the whole OTF unaliased: the OTF is multiplied by the pixel's sinc and the result
  is sampled at the pixel centres. Exact, not an oversample-and-bin approximation. For small
  windows the same linear map is applied as two products with the fine grid's box kernel.

A bank of PSFs (:class:`PsfBank`: defocus × wavelength, what ``vrr simulate`` asks slice by
slice) keeps each wavelength's pupil function per pupil spacing: a defocus only multiplies it by a
separable factor, so a further slice costs its FFTs.

Sampling rules enforced (:class:`~vrr.errors.SamplingError` when a request cannot be met):

- the geometric blur (the spot diagram of 99.5 % of the rays, ±|∇W| including defocus) plus a
  diffraction margin of 2 λ/D on each side must fit in the field ``size × pixel``;
- the wavefront phase changes by less than π between pupil samples;
- at least ``MIN_PUPIL_SAMPLES`` samples span the pupil (a coarser disc is not a disc);
- the FFT buffers fit the memory budget;
- for PSFs returned as PSFs (``aliasing='bounded'``), the phase step along the pupil's rim is at
  most :data:`RIM_PHASE`: the rim's scatter wraps back onto the window coherently, and this keeps
  the window within 1 % of peak of the true PSF. Rendering kernels (``'kernel'``) skip it: their
  L1 error is what a convolution sees, ≤ 1.5 % (docs/psf_period.md).

Energy: the returned window sums to 1; when it holds less than 99 % of the PSF's energy a
:class:`TruncationWarning` says so (the renormalised kernel is then not the true PSF).
"""

from __future__ import annotations

import math
import os
import threading
import warnings
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache
from typing import NamedTuple

import numpy as np
import scipy.fft as sfft

from vrr.checks import MAX_COEFFICIENT_UM, MAX_DEFOCUS_D
from vrr.checks import number as check_number
from vrr.errors import SamplingError, VrrInputError
from vrr.optics import stiles_crawford
from vrr.wavefront.zernike import wavefront_gradient, wavefront_grid

#: Radians per arcminute.
ARCMIN = math.pi / (180.0 * 60.0)

#: Fewest pupil samples across the diameter. Below ~64 the pixelated disc and the sampled
#: high-order terms drift visibly from the continuous pupil (Airy first zero off by > 0.5 %).
MIN_PUPIL_SAMPLES = 64

#: Diffraction margin on each side of the geometric blur that the field must also hold, in λ/D.
DIFFRACTION_MARGIN = 2.0

#: Margin, in λ/D on each side, of the sizes vrr chooses itself (PSF banks): the Airy pattern
#: holds 99 % of its energy only within a radius of about 20 λ/D (1 − EE ≈ 2/(π v)).
TAIL_MARGIN = 20.0

#: Energy fraction below which a window is reported as truncated.
TRUNCATION_LIMIT = 0.99

#: Default memory budget for one PSF's FFT buffers, bytes.
DEFAULT_MAX_MEMORY_BYTES = 4 * 2**30

#: Largest phase step (rad) between pupil samples along the rim for 'bounded' PSFs, from the
#: rim's mean radial slope (the part whose wrapped edge waves add up coherently).
RIM_PHASE = 0.4

#: Error of a window, as a fraction of its peak, per (rim phase step, rad)² (measured against an
#: unaliased matrix-DFT reference: docs/psf_period.md).
RIM_ERROR = 0.035

VIEWS = ("isetbio", "patient")
ALIASING = ("bounded", "kernel")
PRECISIONS = {"double": np.complex128, "single": np.complex64}


class TruncationWarning(UserWarning):
    """The PSF window holds less than 99 % of the PSF's energy."""


class AliasingWarning(UserWarning):
    """The memory budget kept a 'bounded' PSF's period short of its aliasing bound."""


@lru_cache(maxsize=48)
def _pupil_grid(pupil_mm: float, dx_mm: float, sce_rho: float | None):
    """Samples of a disc of diameter ``pupil_mm`` at spacing ``dx_mm`` (origin on a sample).

    Returns (h, amplitude, energy_scale): ``amplitude`` is the dense (2h + 1)² array (row 0 = +y,
    column 0 = −x, the origin at [h, h]; zero outside the disc). Edge samples carry the fraction of
    their cell inside the disc (7 × 7 sub-samples), which keeps the edge round.
    """
    r = pupil_mm / 2.0
    h = int(math.ceil(r / dx_mm + 0.5)) + 1
    # One quadrant (|x|, |y| = k·dx, k = 0 … h), mirrored: the samples and the 7 × 7 sub-sample
    # offsets are symmetric to the bit, so every cell gets the same value as on the full grid,
    # for a quarter of the hypot calls (0.88 → 0.30 ms at 155 samples across).
    k = np.arange(h + 1) * dx_mm
    dist = np.hypot(k[None, :], k[:, None])  # [i, j]: |y| = k[i], |x| = k[j]
    quad = (dist <= r).astype(float)
    edge = np.abs(dist - r) < 0.75 * dx_mm
    if np.any(edge):
        sub = (np.arange(7) - 3) / 7.0 * dx_mm
        sx, sy = np.meshgrid(sub, sub)
        er, ec = np.nonzero(edge)
        ex = k[ec][:, None] + sx.ravel()[None, :]
        ey = k[er][:, None] + sy.ravel()[None, :]
        quad[er, ec] = np.count_nonzero(np.hypot(ex, ey) <= r, axis=1) / sx.size
    fold = np.abs(np.arange(-h, h + 1))  # row 0 = +y and column 0 = −x alike: |index − h|
    amp = quad[np.ix_(fold, fold)]
    xs = np.arange(-h, h + 1) * dx_mm
    X, Y = xs[None, :], -xs[:, None]
    if sce_rho is None:
        a = amp
        energy_scale = float(np.sum(amp) / np.sum(a * a))
    else:
        apod = stiles_crawford.sce_amplitude(np.hypot(X, Y), sce_rho)
        a = amp * apod
        energy_scale = float(np.sum(amp * apod**2) / np.sum(a * a))
    # The grey edge carries the continuous pupil's field at low angles (Σ f·A), but only Σ f²A²
    # of its energy: the rest, the sharp edge's scatter, lies beyond the period. Totals are
    # therefore scaled to the continuous pupil's energy Σ f·A² (this makes the encircled energy
    # of the Airy pattern 83.78 % at any sampling, against ~84.6 % unscaled at 64 samples).
    a.setflags(write=False)
    return h, a, energy_scale


@lru_cache(maxsize=48)
def _wavefront_on_grid(coeff_key: bytes, pupil_mm: float, dx_mm: float):
    """W (µm) on the dense (2h + 1)² pupil grid of :func:`_pupil_grid` (the disc's box)."""
    c = np.frombuffer(coeff_key, dtype=float)
    h = int(math.ceil(pupil_mm / 2.0 / dx_mm + 0.5)) + 1
    t = np.arange(-h, h + 1) * dx_mm / (pupil_mm / 2.0)
    # separable evaluation (exact Chebyshev form): ~10× faster than mode by mode at order 10
    W = wavefront_grid(c, t, -t)
    W.setflags(write=False)
    return W


def _pupil_field(coeff_key: bytes, pupil_mm, wavelength_nm, dx_mm, sce_rho, ctype):
    """The pupil function A·exp(−2πi·W/λ) on the dense grid, without the added defocus.

    Returns (h, field, energy_scale); ``field`` has dtype ``ctype``. Callers keep it for every
    defocus at this wavelength and spacing: a defocus only multiplies it by an outer product
    (:func:`_defocus_factor`), so the exponential over the whole disc is taken once.
    """
    h, amp, energy_scale = _pupil_grid(pupil_mm, dx_mm, sce_rho)
    W = _wavefront_on_grid(coeff_key, pupil_mm, dx_mm)
    if ctype is np.complex64:
        # Single-precision kernels: the exponential only where the pupil is (a fifth of the box
        # lies outside the disc), of the phase reduced to [0, 2π) in double and taken in single
        # (error ≤ 1e-6 of the amplitude; 2.7 → 2.0 ms at 171 samples across).
        inside = amp > 0
        phase = np.remainder(W[inside] * (-2.0 * np.pi / (wavelength_nm * 1e-3)), 2.0 * np.pi)
        field = np.zeros(W.shape, dtype=np.complex64)
        field[inside] = amp[inside].astype(np.float32) * np.exp(1j * phase.astype(np.float32))
        return h, field, energy_scale
    field = amp * np.exp((-2j * np.pi / (wavelength_nm * 1e-3)) * W)
    return h, field.astype(ctype, copy=False), energy_scale


def _defocus_factor(defocus_d, wavelength_nm, dx_mm, h, ctype):
    """exp(−2πi/λ · ΔD·x²/2) at the grid's coordinates x = k·dx, k = −h … h (one axis).

    ΔD·(x² + y²)/2 µm is the defocus term c₂⁰ += ΔD·r²/(4√3), less its piston; it is separable,
    so the 2-D factor is the outer product of this vector with itself (rows: y² = x² on the
    symmetric grid).
    """
    x = np.arange(-h, h + 1) * dx_mm
    return np.exp((-np.pi / (wavelength_nm * 1e-3) * defocus_d) * 1j * (x * x)).astype(ctype)


@lru_cache(maxsize=64)
def _gradient_extent(coeff_key: bytes, pupil_mm: float):
    """Pupil points (mm) and eye-only wavefront slopes (mrad) on a check grid fit for order ~20."""
    c = np.frombuffer(coeff_key, dtype=float)
    r = pupil_mm / 2.0
    t = np.linspace(-1, 1, 81)
    X, Y = np.meshgrid(t, t)
    inside = X**2 + Y**2 <= 1
    th = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    x = np.concatenate([X[inside], np.cos(th)])
    y = np.concatenate([Y[inside], np.sin(th)])
    gx, gy = wavefront_gradient(c, x, y)  # Chebyshev tensor form: ~15× faster than mode by mode
    for arr in (x, y, gx, gy):
        arr.setflags(write=False)
    return x * r, y * r, gx / r, gy / r, int(inside.sum())  # mm, mm, µm/mm = mrad


#: Fraction of the rays (by pupil area) whose spot the field must hold. The last few rays at the
#: rim of a high-order fit can be much steeper than the rest (ISETBio's 10th-order eyes: 30 mrad at
#: the very edge, against ~5 for 99.5 % of the pupil); their energy is what the truncation warning
#: reports, while the pupil sampling still follows the steepest slope.
SPOT_FRACTION = 0.995


def geometric_half_width_mrad(coefficients_um, *, pupil_mm, defocus_d=0.0, fraction=None):
    """Half-width of the spot diagram about the optical axis, mrad.

    A ray through the pupil point (x, y) lands displaced by ∇W (µm/mm = mrad); defocus ΔD adds
    ΔD·(x, y). Returns max(|∂W/∂x|, |∂W/∂y|) over the pupil, or, with ``fraction``, the half-width
    that holds that fraction of the rays (pupil-area weighted).
    """
    c = np.ascontiguousarray(coefficients_um, dtype=float)
    x, y, gx, gy, n_area = _gradient_extent(c.tobytes(), float(pupil_mm))
    d = float(defocus_d)
    g = np.maximum(np.abs(gx + d * x), np.abs(gy + d * y))
    if fraction is None:
        return float(g.max())
    return _quantile(g[:n_area], fraction)


def _quantile(values, fraction):
    """``np.quantile(values, fraction)`` (its default 'linear' rule, the same number to the bit)
    from two order statistics, in half its time on the check grid's ~5000 slopes (0.39 → 0.20 ms
    measured), which every PSF's plan reads: a 31-wavelength bank plans ~600 of them."""
    v = np.asarray(values, dtype=float).ravel()
    pos = fraction * (v.size - 1)
    lo = int(math.floor(pos))
    hi = min(lo + 1, v.size - 1)
    part = np.partition(v, (lo, hi))
    a, b, t = float(part[lo]), float(part[hi]), pos - lo
    # numpy's _lerp: a + (b − a)·t, taken from b's side where t ≥ 0.5
    return b - (b - a) * (1.0 - t) if t >= 0.5 else a + (b - a) * t


def required_size(coefficients_um, *, pupil_mm, wavelength_nm, pixel_arcmin, defocus_d=0.0,
                  margin=DIFFRACTION_MARGIN) -> int:
    """Smallest odd PSF size (pixels) whose field holds the geometric blur plus ``margin`` λ/D
    on each side (the sampling rule's minimum by default; :data:`TAIL_MARGIN` holds the tail)."""
    g = geometric_half_width_mrad(coefficients_um, pupil_mm=pupil_mm, defocus_d=defocus_d,
                                  fraction=SPOT_FRACTION) * 1e-3
    lam_d = wavelength_nm * 1e-6 / pupil_mm
    field = 2.0 * g + 2.0 * margin * lam_d
    n = int(math.ceil(field / (pixel_arcmin * ARCMIN) - 1e-9))
    return max(1, n + (1 - n % 2))


def _buffer_bytes(P, mp):
    """Bytes of FFT buffers one PSF holds at a time (P² fine grid, mp² pupil), generously."""
    return 48 * P * P + 40 * mp * mp


def _grid(L, lam_mm, a, pupil_mm, integrate):
    """(L, dx, q, P, h, mp) for a period of at least ``L`` pixels (an FFT-friendly length)."""
    L = sfft.next_fast_len(int(L), real=False)
    dx = lam_mm / (L * a)
    h = int(math.ceil(pupil_mm / 2.0 / dx + 0.5)) + 1
    mp = 2 * h + 1
    if integrate:
        q = max(1, math.ceil((2 * mp - 1) / L))
        P = q * L
        while sfft.next_fast_len(P) != P:  # keep P a multiple of L and FFT-friendly
            q += 1
            P = q * L
    else:
        q, P = 1, L
    return L, dx, q, P, h, mp


def _largest_period(want, base, lam_mm, a, pupil_mm, integrate, budget):
    """The largest period in [base, want] pixels whose buffers fit ``budget`` bytes, or None
    where not even ``base`` fits (the caller's budget error then says so)."""
    def fits(L):
        _, _, _, P, _, mp = _grid(L, lam_mm, a, pupil_mm, integrate)
        return _buffer_bytes(P, mp) <= budget
    if fits(want):
        return want
    if not fits(base):
        return None
    lo, hi = base, want
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if fits(mid) else (lo, mid)
    return lo


def _plan(coefficients_um, pupil_mm, wavelength_nm, pixel_arcmin, size, defocus_d, integrate,
          max_memory_bytes, aliasing="bounded"):
    """Choose the period L (pixels), the pupil spacing and the fine-grid factor q for one PSF.

    ``aliasing``: 'bounded' also holds the pupil rim's phase step to :data:`RIM_PHASE` (the
    window within 1 % of peak of the true PSF); 'kernel' keeps the Nyquist rule alone
    (docs/psf_period.md).
    """
    a = pixel_arcmin * ARCMIN
    lam_mm = wavelength_nm * 1e-6
    # both half-widths of geometric_half_width_mrad from one pass over the check grid
    c = np.ascontiguousarray(coefficients_um, dtype=float)
    x, y, gx, gy, n_area = _gradient_extent(c.tobytes(), float(pupil_mm))
    d = float(defocus_d)
    spot = np.maximum(np.abs(gx + d * x), np.abs(gy + d * y))
    g = float(spot.max()) * 1e-3
    g_spot = _quantile(spot[:n_area], SPOT_FRACTION) * 1e-3
    field_needed = 2.0 * g_spot + 2.0 * DIFFRACTION_MARGIN * lam_mm / pupil_mm
    if size * a < field_needed * (1 - 1e-9):
        need = required_size(coefficients_um, pupil_mm=pupil_mm, wavelength_nm=wavelength_nm,
                             pixel_arcmin=pixel_arcmin, defocus_d=defocus_d)
        raise SamplingError(
            f"`size` {size} × {pixel_arcmin:g}′ cannot hold this PSF (defocus {defocus_d:+.3g} D: "
            f"geometric blur {2 * g_spot / ARCMIN:.1f}′ across plus diffraction); "
            f"use size ≥ {need} or larger pixels")
    # Period L ≥ size (no aliasing); phase step < π between pupil samples (dx·g < λ/2, with 10 %
    # margin); at least MIN_PUPIL_SAMPLES across the pupil.
    L = max(size, math.ceil(2.2 * g / a), math.ceil(MIN_PUPIL_SAMPLES * lam_mm / (pupil_mm * a)))
    budget = DEFAULT_MAX_MEMORY_BYTES if max_memory_bytes is None else max_memory_bytes
    if aliasing == "bounded":
        # The sampled rim's edge waves alias back onto the window coherently; the error is
        # about 3.5 % of peak × (rim phase step, rad)² (measured, docs/psf_period.md).
        # Only the rim's radial slope common to all of it adds up coherently (at the centre of a
        # defocused PSF); the rest scatters the wrapped waves (keratoconus-like 5 mm: 0.3 %).
        rim = slice(n_area, None)
        radial = ((gx[rim] + d * x[rim]) * x[rim] + (gy[rim] + d * y[rim]) * y[rim])
        g_rim = abs(float(np.mean(radial))) / (pupil_mm / 2.0) * 1e-3
        L_rim = math.ceil(2.0 * math.pi * g_rim / (RIM_PHASE * a))
        if L_rim > L:
            fits = _largest_period(L_rim, L, lam_mm, a, pupil_mm, integrate, budget)
            if fits is not None and fits < L_rim:
                step = 2.0 * math.pi * g_rim / (fits * a)
                warnings.warn(
                    f"PSF period held to {fits} px by the memory budget: the pupil rim's phase "
                    f"steps {step:.2f} rad, so the window may be ~{RIM_ERROR * step**2:.0%} of "
                    "peak off the true PSF (raise the memory budget, or use larger pixels)",
                    AliasingWarning, stacklevel=3)
            L = L if fits is None else fits
    L, dx, q, P, h, mp = _grid(L, lam_mm, a, pupil_mm, integrate)
    need_bytes = _buffer_bytes(P, mp)
    if need_bytes > budget:
        raise SamplingError(
            f"this PSF needs {need_bytes / 2**30:.1f} GiB of FFT buffers ({P}² samples: pupil "
            f"{pupil_mm:g} mm, {size} × {pixel_arcmin:g}′ at {wavelength_nm:g} nm), over the "
            f"budget of {budget / 2**30:.1f} GiB; use larger pixels, a smaller size or pupil, "
            "or raise the memory budget")
    return L, dx, q, P, h


def psf_from_coefficients(coefficients_um, *, pupil_mm, wavelength_nm, pixel_arcmin, size,
                          defocus_d=0.0, sce_rho=None, integrate=True, view="isetbio",
                          max_memory_bytes=None, return_energy=False, workers=None,
                          precision="double", aliasing="bounded"):
    """PSF(s) of a pupil with the given aberrations, on an N×N grid, each summing to 1.

    Parameters
    ----------
    coefficients_um : array_like
        OSA coefficients (µm, j from 0) over *this* pupil, at *this* wavelength (rescaling, tilt
        policy and chromatic defocus are the caller's: see :func:`psf`).
    pupil_mm : float
        Pupil diameter, mm.
    wavelength_nm : float
        Wavelength, nm.
    pixel_arcmin : float
        Pixel pitch, arcmin.
    size : int
        N, pixels per side; the PSF centre is at ``(N//2, N//2)``.
    defocus_d : float or array_like
        Added defocus ΔD, diopters (positive = myopic); an array gives a stack.
    sce_rho : float, optional
        Stiles–Crawford peakedness ρ, mm⁻² (amplitude 10^(−ρr²/2)); None for no apodisation.
    integrate : bool
        True: each pixel holds the energy over its area. False: point samples at pixel centres.
    view : {'isetbio', 'patient'}
        Orientation (module docstring).
    max_memory_bytes : int, optional
        Budget for the FFT buffers of one PSF (default 4 GiB).
    return_energy : bool
        Also return the fraction of the PSF's energy inside the window (before renormalising).
    workers : int, optional
        Threads for scipy.fft (default: all cores).
    precision : {'double', 'single'}
        FFT precision. 'single' (complex64) is 3–5× faster, with errors ~1e-7 of the peak: what
        rendering kernels use; 'double' is the default for PSFs returned to the user.
    aliasing : {'bounded', 'kernel'}
        'bounded' (default): the period is long enough that the window is within 1 % of peak of
        the true (unaliased) PSF over the window. 'kernel': the Nyquist period alone, up to ~100×
        cheaper for small, strongly defocused windows, peak errors up to ~10 % at their centre
        but ≤ 1.5 % in L1 (the error a convolution sees): what rendering kernels use
        (docs/psf_period.md).

    Returns
    -------
    ndarray, float64, shape (N, N) or (len(defocus_d), N, N)
        Dimensionless, non-negative, each PSF summing to 1.
    """
    c = np.ascontiguousarray(coefficients_um, dtype=float).ravel()
    if not np.all(np.isfinite(c)):
        raise VrrInputError("`coefficients_um` must be finite numbers (µm); got NaN or inf")
    if np.any(np.abs(c) > MAX_COEFFICIENT_UM):
        raise VrrInputError(f"`coefficients_um` must be within ±{MAX_COEFFICIENT_UM:g} µm (10 mm "
                            f"of wavefront); got {float(np.max(np.abs(c))):g}")
    pupil_mm = check_number(pupil_mm, "pupil_mm", "mm")
    wavelength_nm = check_number(wavelength_nm, "wavelength_nm", "nm")
    pixel_arcmin = check_number(pixel_arcmin, "pixel_arcmin", "arcmin")
    if int(size) != size or size < 1:
        raise VrrInputError(f"`size` must be a positive whole number of pixels; got {size}")
    size = int(size)
    if view not in VIEWS:
        raise VrrInputError(f"`view` must be one of {', '.join(map(repr, VIEWS))}; got {view!r}")
    if precision not in PRECISIONS:
        raise VrrInputError(f"`precision` must be one of {', '.join(map(repr, PRECISIONS))}; "
                            f"got {precision!r}")
    _check_aliasing(aliasing)
    if sce_rho is not None:
        sce_rho = float(sce_rho)
        if not (math.isfinite(sce_rho) and sce_rho >= 0):
            raise VrrInputError(f"`sce_rho` must be ≥ 0 mm⁻²; got {sce_rho}")
    dd = _checked_defocus(defocus_d)
    out, energy = _psf_stack(c, pupil_mm, wavelength_nm, pixel_arcmin, size, dd.ravel(), sce_rho,
                             integrate, max_memory_bytes, workers, PRECISIONS[precision], {},
                             aliasing=aliasing)
    _warn_truncation(energy, size, pixel_arcmin, 2)
    if view == "patient":
        out = out[:, ::-1, :]
    out = np.ascontiguousarray(out.reshape(dd.shape + (size, size)))
    if return_energy:
        return out, energy.reshape(dd.shape)
    return out


def _check_aliasing(aliasing):
    if aliasing not in ALIASING:
        raise VrrInputError(f"`aliasing` must be one of {', '.join(map(repr, ALIASING))}; "
                            f"got {aliasing!r}")


def _checked_defocus(defocus_d):
    dd = np.asarray(defocus_d, dtype=float)
    if not np.all(np.isfinite(dd)):
        raise VrrInputError(f"`defocus_d` must be finite diopters; got {defocus_d}")
    if np.any(np.abs(dd) > MAX_DEFOCUS_D):
        raise VrrInputError(f"`defocus_d` must be within ±{MAX_DEFOCUS_D:g} D (the vergence of "
                            f"a point 1 cm away); got {float(np.max(np.abs(dd))):g}")
    return dd


def _warn_truncation(energy, size, pixel_arcmin, stacklevel):
    low = energy < TRUNCATION_LIMIT
    if np.any(low):
        warnings.warn(
            f"PSF window {size} × {pixel_arcmin:g}′ holds only {energy[low].min():.1%} of the "
            "energy; the renormalised kernel is not the true PSF (use a larger size)",
            TruncationWarning, stacklevel=stacklevel + 1)


def _psf_stack(c, pupil_mm, wavelength_nm, pixel_arcmin, size, defoci, sce_rho, integrate,
               max_memory_bytes, workers, ctype, fields, plans=None, aliasing="bounded"):
    """PSFs (n, size, size; ISETBio view) and energy fractions of one wavelength's coefficients.

    ``fields`` maps a pupil spacing (mm) to its pupil function (:func:`_pupil_field`) and is
    filled in: a caller that keeps it pays one exponential over the disc per spacing, not per
    defocus (only the spacing changes with the period L, which grows with the blur). ``plans``:
    the :func:`_plan` of each defocus, if the caller has made them.
    """
    key = c.tobytes()
    out = np.empty((len(defoci), size, size))
    energy = np.empty(len(defoci))
    for i, d in enumerate(defoci):
        d = float(d)
        L, dx, q, P, h = plans[i] if plans is not None else _plan(
            c, pupil_mm, wavelength_nm, pixel_arcmin, size, d, integrate, max_memory_bytes,
            aliasing)
        entry = fields.get(dx)
        if entry is None:
            entry = _pupil_field(key, pupil_mm, wavelength_nm, dx, sce_rho, ctype)
            fields[dx] = entry
        h, field, scale = entry
        factor = _defocus_factor(d, wavelength_nm, dx, h, ctype) if d != 0 else None
        out[i], energy[i] = _psf_window(field, h, scale, factor, size, L, q, P, integrate,
                                        workers, ctype)
    return out, energy


#: Pixel integration by two products with the fine grid's box kernel B (size × P) instead of the
#: OTF's transform (P²): the same linear map, so the same numbers to round-off. Used while B has
#: at most this many elements, i.e. ≥ 8 columns per serial BLAS block (:func:`_serial_matmul`).
#: Measured per complex64 PSF (2-core Xeon): 25 px, P = 294: 2.3 against 2.9 ms; 81 px, P = 243:
#: 1.3 against 2.0 ms; beyond it the blocks thin out (25 px, P = 1350: 36 against 29 ms).
MATRIX_INTEGRATION_MAX_ELEMENTS = 2**15


@lru_cache(maxsize=32)
def _box_matrix(P: int, L: int, size: int, dtype):
    """Rows that box-average a P-periodic fine grid and sample it at the output pixel centres.

    Row i, for pixel offset k = i − size//2, holds b[(s − q·k) mod P] (q = P/L fine samples per
    pixel), where b is the fine grid's periodic kernel whose DFT is the pixel's sinc(f/L) at the
    DFT frequencies f (the spectral route's multiplier, Nyquist bin included). So
    ``B @ I @ B.T`` equals multiplying the spectrum of the intensity I by the sinc and sampling at
    the pixel centres, exactly; one pixel's energy is the intensity's box integral in units where
    the full period sums to (L/P)²·ΣI.
    """
    q = P // L
    f = sfft.fftfreq(P, 1.0 / P)
    b = sfft.ifft(np.sinc(f / L)).real  # real: the sinc is even (the Nyquist bin is its own pair)
    k = np.arange(size) - size // 2
    s = np.arange(P)
    B = b[(s[None, :] - q * k[:, None]) % P].astype(dtype)
    B.setflags(write=False)
    return B


#: Multiply-adds per matrix-product call below which OpenBLAS stays on the calling thread (its
#: SMP threshold, 65536 × GEMM_MULTITHREAD_THRESHOLD 4).
SERIAL_MATMUL_MACS = 2**18


def _serial_matmul(a, x):
    """a @ x in column blocks small enough for BLAS to run each on the calling thread.

    Woken OpenBLAS threads spin between calls against pocketfft's threads: at P = 350 an FFT
    then one threaded product took 0.9 ms against 0.43 ms in blocks, and the simulation
    benchmark's bank 10 s against 1.2 s while another process kept one of the 2 cores busy.
    """
    m, k = a.shape
    n = x.shape[1]
    step = max(1, SERIAL_MATMUL_MACS // max(m * k, 1))
    if step >= n:
        return a @ x
    out = np.empty((m, n), dtype=np.result_type(a, x))
    for s in range(0, n, step):
        np.matmul(a, x[:, s:s + step], out=out[:, s:s + step])
    return out


def _psf_window(field, h, energy_scale, factor, size, L, q, P, integrate, workers, ctype):
    """The window (size², float64, sum 1) and its energy fraction for one pupil field.

    ``field`` is the dense (2h + 1)² pupil function; ``factor`` the 1-D defocus factor
    (:func:`_defocus_factor`) or None; L, q, P from :func:`_plan`.
    """
    mp = 2 * h + 1
    workers = -1 if workers is None else workers
    idx = np.arange(size) - size // 2
    if integrate:
        # the pupil times its defocus factor written straight into the zero-padded FFT buffer
        buf = np.zeros((P, P), dtype=ctype)
        values = buf[:mp, :mp]
    else:
        values = np.empty((mp, mp), dtype=ctype)
    if factor is not None:
        np.multiply(field, factor[:, None], out=values)
        values *= factor[None, :]
    else:
        values[...] = field
    if not integrate:
        # Period of L pixels: fold the pupil onto L × L (the DFT of a wider grid aliases, exactly):
        # samples that share an index mod L are summed; the origin sample goes to index 0
        # (ifftshift convention), negative offsets wrap.
        n = -(-mp // P) * P
        wide = np.zeros((n, n), dtype=ctype)
        wide[:mp, :mp] = values
        folded = wide.reshape(n // P, P, n // P, P).sum(axis=(0, 2))
        folded = np.roll(folded, (-h, -h), axis=(0, 1))
        U = sfft.fft2(folded, workers=workers, overwrite_x=True)
        period = U.real**2
        period += U.imag**2
        window = period[np.ix_(idx % P, idx % P)]
        total = float(period.sum(dtype=np.float64)) * energy_scale
    else:
        # Pruned 2-D FFT, zero-padded to P × P: only the mp pupil rows are transformed along x.
        # The pupil sits at the grid's corner, not centred on index 0 (the ifftshift convention):
        # a circular shift of the pupil only multiplies U by a linear phase, which |U|² drops
        # (0.48 against 0.78 ms at P = 350 without the wrapped copies). Both passes run in the
        # one buffer, in place: no padded copies (3–14 % of a complex64 PSF at P = 252–420).
        rows = buf[:mp]
        done = sfft.fft(rows, axis=1, workers=workers, overwrite_x=True)
        if not np.shares_memory(done, buf):
            rows[...] = done  # scipy.fft may return a new array: keep the buffer's copy
        U = sfft.fft(buf, axis=0, workers=workers, overwrite_x=True)
        del rows, done, buf, values
        intensity = U.real**2
        intensity += U.imag**2
        del U
        # P ≥ 2·mp − 1 holds the whole OTF unaliased; the pixel box multiplies it by sinc(f/L).
        if size * P <= MATRIX_INTEGRATION_MAX_ELEMENTS:
            B = _box_matrix(P, L, size, intensity.dtype)
            window = _serial_matmul(_serial_matmul(B, intensity), B.T)
            total = float(intensity.sum(dtype=np.float64)) * (L / P) ** 2 * energy_scale
        else:
            # Sampling the box-averaged intensity at pixel centres (every q-th fine sample) folds
            # the spectrum's rows by q; the columns are inverted at full length, then decimated.
            spec = sfft.rfft2(intensity, workers=workers)
            del intensity
            f_r = sfft.fftfreq(P, 1.0 / P)
            f_c = sfft.rfftfreq(P, 1.0 / P)
            spec *= np.sinc(f_r / L).astype(spec.real.dtype)[:, None]
            spec *= np.sinc(f_c / L).astype(spec.real.dtype)[None, :]
            spec = spec.reshape(q, L, -1).sum(axis=0)
            spec = sfft.ifft(spec, axis=0, workers=workers) * q
            period = sfft.irfft(spec, n=P, axis=1, workers=workers)[:, ::q]
            window = period[np.ix_(idx % L, idx % L)]
            total = float(period.sum(dtype=np.float64)) * energy_scale
    window = np.clip(window.astype(np.float64), 0.0, None)
    s = window.sum()
    if not (s > 0 and np.isfinite(s)):
        raise RuntimeError("PSF computation produced no energy in the window")
    return window / s, float(s / total)


#: Bytes of pupil functions a :class:`PsfBank` keeps between requests (least recently used
#: dropped first). The simulation benchmark's 31 wavelengths × 5 periods take ~35 MiB.
DEFAULT_FIELD_CACHE_BYTES = 64 * 2**20


class PsfBank:
    """PSFs of one eye at a fixed pupil, pixel pitch and wavelengths, for any defocus on request.

    What does not depend on the defocus is prepared once: the coefficients at each wavelength
    (the pupil is rescaled once; the wavelengths differ only in their chromatic c₂⁰), and, per
    wavelength and pupil spacing, the pupil function A·exp(−2πi·W/λ) — a defocus only multiplies
    it by a separable factor. So a request for another defocus (a render asks slice by slice)
    costs its FFTs, not a new pupil. The wavelengths of a request run in parallel threads (as
    many as ``workers`` and the memory budget allow). The numbers are those of
    :func:`psf_from_coefficients` with the same coefficients, to round-off.

    Parameters
    ----------
    eye : vrr.optics.eye.Eye
    pupil_mm : float
        Pupil diameter, mm (≤ the measured pupil).
    wavelengths_nm : array_like, shape (n_w,)
        Wavelengths, nm; each gets the eye's chromatic defocus re its data wavelength (``lca``).
    pixel_arcmin : float
        Pixel pitch, arcmin.
    lca, keep_tilt, sce, view, integrate
        As for :func:`psf`.
    precision, workers, max_memory_bytes, aliasing
        As for :func:`psf_from_coefficients`.
    cache_bytes : int, optional
        Bytes of pupil functions kept between requests (default :data:`DEFAULT_FIELD_CACHE_BYTES`).
    """

    def __init__(self, eye, *, pupil_mm, wavelengths_nm, pixel_arcmin, lca=True, keep_tilt=False,
                 sce=False, view="isetbio", integrate=True, precision="double", workers=None,
                 max_memory_bytes=None, cache_bytes=None, aliasing="bounded"):
        self.pupil_mm = check_number(pupil_mm, "pupil_mm", "mm")
        self.pixel_arcmin = check_number(pixel_arcmin, "pixel_arcmin", "arcmin")
        wl = np.atleast_1d(np.asarray(wavelengths_nm, dtype=float)).ravel()
        if wl.size == 0:
            raise VrrInputError("`wavelengths_nm` is empty; give at least one wavelength, nm")
        self.wavelengths_nm = np.array([check_number(w, "wavelengths_nm", "nm") for w in wl])
        if view not in VIEWS:
            raise VrrInputError(f"`view` must be one of {', '.join(map(repr, VIEWS))}; "
                                f"got {view!r}")
        self.view, self.integrate = view, bool(integrate)
        _check_aliasing(aliasing)
        self.aliasing = aliasing
        self._fields: dict = {}  # (wavelength index, pupil spacing mm) → _pupil_field, LRU order
        self._field_bytes = 0
        self._lock = threading.Lock()  # wavelengths run in threads (psfs)
        self.precision = precision
        self.workers, self.max_memory_bytes = workers, max_memory_bytes
        self.cache_bytes = DEFAULT_FIELD_CACHE_BYTES if cache_bytes is None else int(cache_bytes)
        eye = eye.at_pupil(self.pupil_mm)  # rescaled once: the wavelengths differ only in c₂⁰
        self.coefficients = [
            np.ascontiguousarray(eye.coefficients_for(self.pupil_mm, wavelength_nm=w, lca=lca,
                                                      keep_tilt=keep_tilt), dtype=float)
            for w in self.wavelengths_nm]
        self.sce_rho = [stiles_crawford.sce_rho(w) if sce else None for w in self.wavelengths_nm]

    @property
    def precision(self) -> str:
        """FFT precision, 'double' or 'single'; changing it drops the kept pupil functions."""
        return self._precision

    @precision.setter
    def precision(self, precision):
        if precision not in PRECISIONS:
            raise VrrInputError(f"`precision` must be one of {', '.join(map(repr, PRECISIONS))}; "
                                f"got {precision!r}")
        if precision != getattr(self, "_precision", None):
            self._precision, self.ctype = precision, PRECISIONS[precision]
            self._fields.clear()
            self._field_bytes = 0

    def _threads(self) -> int:
        """Threads ``workers`` asks for (scipy.fft's convention: None or −1 all cores)."""
        cores = os.cpu_count() or 1
        w = -1 if self.workers is None else int(self.workers)
        return w if w > 0 else max(1, cores + 1 + w)

    def required_size(self, defocus_d, margin=TAIL_MARGIN) -> int:
        """Smallest odd size (pixels) that holds every wavelength's PSF at these defoci (D)."""
        dd = np.atleast_1d(_checked_defocus(defocus_d)).ravel()
        return max(required_size(c, pupil_mm=self.pupil_mm, wavelength_nm=w,
                                 pixel_arcmin=self.pixel_arcmin, defocus_d=d, margin=margin)
                   for c, w in zip(self.coefficients, self.wavelengths_nm, strict=True)
                   for d in dd)

    def psfs(self, defocus_d, size=None):
        """PSFs for every defocus × wavelength: float64, shape (n_d, n_w, size, size), each sum 1.

        ``defocus_d`` (D, array_like); ``size`` (pixels) defaults to :meth:`required_size`.
        """
        dd = np.atleast_1d(_checked_defocus(defocus_d)).ravel()
        if size is None:
            size = self.required_size(dd)
        if int(size) != size or size < 1:
            raise VrrInputError(f"`size` must be a positive whole number of pixels; got {size}")
        size = int(size)
        n_w = self.wavelengths_nm.size
        out = np.empty((dd.size, n_w, size, size))
        energy = np.empty((dd.size, n_w))
        # Plans first, here: a request that cannot be sampled fails before any work starts.
        plans = [[_plan(c, self.pupil_mm, w, self.pixel_arcmin, size, float(d), self.integrate,
                        self.max_memory_bytes, self.aliasing) for d in dd]
                 for c, w in zip(self.coefficients, self.wavelengths_nm, strict=True)]
        peak = max(_buffer_bytes(p[3], 2 * p[4] + 1) for row in plans for p in row)
        budget = (DEFAULT_MAX_MEMORY_BYTES if self.max_memory_bytes is None
                  else self.max_memory_bytes)
        # Wavelengths run in parallel threads, one FFT thread each (each thread holds one PSF's
        # buffers, so no more threads than the budget holds): small PSFs leave pocketfft's
        # threads idle and most of a PSF's numpy passes release the GIL (the simulation
        # benchmark's bank on 2 cores: 1.12 → 0.71 s).
        threads = max(1, min(self._threads(), n_w, int(budget // peak)))

        def one(k):
            return _psf_stack(self.coefficients[k], self.pupil_mm, self.wavelengths_nm[k],
                              self.pixel_arcmin, size, dd, self.sce_rho[k], self.integrate,
                              self.max_memory_bytes, self.workers if threads == 1 else 1,
                              self.ctype, _FieldView(self, k), plans[k])

        if threads == 1:
            results = [one(k) for k in range(n_w)]
        else:
            with ThreadPoolExecutor(threads) as pool:
                results = list(pool.map(one, range(n_w)))
        for k, (o, e) in enumerate(results):
            out[:, k], energy[:, k] = o, e
        _warn_truncation(energy, size, self.pixel_arcmin, 2)
        if self.view == "patient":
            out = np.ascontiguousarray(out[:, :, ::-1, :])
        return out

    def _keep(self, key, value):
        with self._lock:
            self._fields[key] = value
            self._field_bytes += value[1].nbytes
            while self._field_bytes > self.cache_bytes and len(self._fields) > 1:
                oldest = next(iter(self._fields))
                self._field_bytes -= self._fields.pop(oldest)[1].nbytes

    def _get(self, key):
        with self._lock:
            value = self._fields.pop(key, None)
            if value is not None:
                self._fields[key] = value  # re-inserted: most recently used last
            return value


class _FieldView:
    """One wavelength's entries of a :class:`PsfBank`'s pupil-function cache, as a mapping."""

    def __init__(self, bank, k):
        self.bank, self.k = bank, k

    def get(self, dx):
        return self.bank._get((self.k, dx))

    def __setitem__(self, dx, value):
        self.bank._keep((self.k, dx), value)


class KernelBank:
    """Rendering kernels per slice: each channel's patient-view PSF at one defocus, cached.

    A callable ``bank(defocus_d, channel)`` for :func:`vrr.engine.composite.render_slices`: the
    wavelengths of a :class:`PsfBank` weighted into channels (``weights``: channels ×
    wavelengths, rows summing to 1), float32, computed on the first request for a slice and kept.
    One PsfBank serves every slice, so each wavelength's pupil function is built once and a slice
    costs its FFTs (benchmarks/simulate.py's 20 slices × 31 wavelengths on 2 cores: 3.2 s with a
    fresh bank per slice, 0.8 s). Kernels are sized for the spectrum's ends (where the chromatic
    defocus is largest) with the diffraction tail to :data:`TAIL_MARGIN` λ/D; renderers crop them
    to a stated energy. ``precision`` is 'single' (complex64, errors ~1e-7 of the peak) unless
    set otherwise (benchmarks/accuracy.py studies 'double').

    Parameters
    ----------
    eye : vrr.optics.eye.Eye
    pupil_mm, pixel_arcmin : float
        Pupil diameter (mm) and pixel pitch (arcmin).
    weights : array_like, shape (channels, n_w)
        Weight of each wavelength in each channel, rows summing to 1.
    wavelengths_nm : array_like, shape (n_w,)
        Wavelengths, nm.
    lca, keep_tilt, sce, precision, max_memory_bytes, workers
        As for :class:`PsfBank`.

    Attributes
    ----------
    sizes : dict
        {slice ΔD (D, rounded): kernel size in pixels before cropping}.
    """

    def __init__(self, eye, *, pupil_mm, pixel_arcmin, weights, wavelengths_nm, lca=True,
                 keep_tilt=False, sce=False, precision="single", max_memory_bytes=None,
                 workers=None):
        self.bank = PsfBank(eye, wavelengths_nm=wavelengths_nm, pupil_mm=pupil_mm,
                            pixel_arcmin=pixel_arcmin, lca=lca, keep_tilt=keep_tilt, sce=sce,
                            view="patient", precision=precision,
                            max_memory_bytes=max_memory_bytes, workers=workers,
                            aliasing="kernel")
        self.weights = np.asarray(weights, dtype=float)
        n_w = self.bank.wavelengths_nm.size
        if (self.weights.ndim != 2 or self.weights.shape[1] != n_w
                or not np.all(np.isfinite(self.weights)) or np.any(self.weights < 0)):
            raise VrrInputError(f"`weights` must be non-negative, shape (channels, {n_w}); got "
                                f"shape {self.weights.shape}")
        self.weights = self.weights / self.weights.sum(axis=1, keepdims=True)
        self.wavelengths_nm = self.bank.wavelengths_nm
        self._cache: dict[float, np.ndarray] = {}
        self.sizes: dict[float, int] = {}
        b = self.bank
        lo, hi = int(np.argmin(b.wavelengths_nm)), int(np.argmax(b.wavelengths_nm))
        self._ends = [(b.wavelengths_nm[k], b.coefficients[k]) for k in (lo, hi)]

    @property
    def precision(self) -> str:
        """FFT precision of the kernels, 'single' or 'double' (changing it drops the cache)."""
        return self.bank.precision

    @precision.setter
    def precision(self, precision):
        if precision != self.bank.precision:
            self.bank.precision = precision
            self._cache.clear()

    def size_for(self, defocus_d) -> int:
        """Kernel size (pixels) at ``defocus_d`` (D): both ends of the spectrum held."""
        b = self.bank
        return max(required_size(c, pupil_mm=b.pupil_mm, wavelength_nm=w,
                                 pixel_arcmin=b.pixel_arcmin, defocus_d=defocus_d,
                                 margin=TAIL_MARGIN) for w, c in self._ends)

    def buffer_bytes(self, defocus_d, size) -> float:
        """Bytes of FFT buffers one PSF of ``size`` pixels at ``defocus_d`` (D) holds at a time,
        the larger of the spectrum's two ends (what a render must have room for per slice)."""
        b = self.bank
        return max(float(_buffer_bytes(plan[3], 2 * plan[4] + 1)) for plan in (
            _plan(c, b.pupil_mm, w, b.pixel_arcmin, int(size), float(defocus_d), b.integrate,
                  math.inf, b.aliasing) for w, c in self._ends))

    def kernels(self, defocus_d) -> np.ndarray:
        """Every channel's kernel at ``defocus_d`` (D): float32, (channels, n, n), each sum 1."""
        key = round(float(defocus_d), 9)
        if key not in self._cache:
            size = self.size_for(key)
            with warnings.catch_warnings():
                # rendering kernels are cropped to a stated energy anyway (crop_energy)
                warnings.simplefilter("ignore", TruncationWarning)
                psfs = self.bank.psfs([key], size)[0]
            self._cache[key] = np.einsum("cw,wij->cij", self.weights, psfs).astype(np.float32)
            self.sizes[key] = size
        return self._cache[key]

    def __call__(self, defocus_d, channel):
        """The kernel of ``channel`` (None: the first, for a render that shares one kernel)."""
        return self.kernels(defocus_d)[0 if channel is None else channel]


def psf(eye, *, pupil_mm, wavelength_nm, pixel_arcmin, size, defocus_d=0.0, lca=True,
        keep_tilt=False, sce=False, view="isetbio", integrate=True, precision="double",
        max_memory_bytes=None, workers=None, return_energy=False, aliasing="bounded"):
    """The PSF of an eye: the one function to ask for a PSF (:class:`PsfBank` for many).

    The eye's coefficients rescaled to ``pupil_mm``, tilt dropped unless ``keep_tilt``, its
    chromatic defocus at ``wavelength_nm`` re the data wavelength added (``lca``), and
    ``defocus_d`` added; then :func:`psf_from_coefficients` (sampling rules, orientation and
    pixel integration: docs/conventions.md, "PSF").

    Parameters
    ----------
    eye : vrr.optics.eye.Eye
        The eye (``Eye.aberration_free()`` for a perfect one, data at 555 nm).
    pupil_mm : float
        Pupil diameter, mm (≤ the measured pupil).
    wavelength_nm : float
        Wavelength, nm.
    pixel_arcmin : float
        Pixel pitch, arcmin.
    size : int
        N, pixels per side; centre at ``(N//2, N//2)``.
    defocus_d : float or array_like
        Added defocus ΔD, D (positive = myopic); an array gives a stack.
    lca, keep_tilt, sce : bool
        Chromatic defocus (default on), keep tilt, Stiles–Crawford apodisation (amplitude
        10^(−ρr²/2), Berendschot et al.'s ρ at this wavelength).
    view : {'isetbio', 'patient'}
        ISETBio's orientation (default) or the patient's (rows reversed: the blurring kernel).
    integrate : bool
        Pixel-integrated values (default) or point samples at pixel centres.
    precision, max_memory_bytes, workers, return_energy, aliasing
        As for :func:`psf_from_coefficients`.

    Returns
    -------
    ndarray, float64, shape (N, N) or (len(defocus_d), N, N)
        Each PSF sums to 1.
    """
    if not hasattr(eye, "coefficients_for"):
        raise VrrInputError(f"`eye` must be a vrr.Eye; got {type(eye).__name__}")
    c = eye.coefficients_for(pupil_mm, wavelength_nm=wavelength_nm, lca=lca,
                             keep_tilt=keep_tilt)
    rho = stiles_crawford.sce_rho(wavelength_nm) if sce else None
    return psf_from_coefficients(c, pupil_mm=pupil_mm, wavelength_nm=wavelength_nm,
                                 pixel_arcmin=pixel_arcmin, size=size, defocus_d=defocus_d,
                                 sce_rho=rho, view=view, integrate=integrate,
                                 max_memory_bytes=max_memory_bytes, return_energy=return_energy,
                                 workers=workers, precision=precision, aliasing=aliasing)


class SamplingPlan(NamedTuple):
    """The grid the sampling rules choose for one PSF (module notes).

    ``period_px``: the PSF's period L, whole output pixels (≥ the window); ``pupil_spacing_mm``:
    the pupil sample spacing dx, mm (λ/dx is L pixels); ``fine_factor``: q fine samples per pixel
    of the pixel-integrated route; ``fine_px``: P = q·L, the fine grid's side; ``half_width``: h,
    the pupil grid is 2h + 1 samples across.
    """

    period_px: int
    pupil_spacing_mm: float
    fine_factor: int
    fine_px: int
    half_width: int


def sampling_plan(coefficients_um, *, pupil_mm, wavelength_nm, pixel_arcmin, size,
                  defocus_d=0.0, integrate=True, max_memory_bytes=None,
                  aliasing="bounded") -> SamplingPlan:
    """The :class:`SamplingPlan` of the PSF :func:`psf_from_coefficients` would compute for these
    arguments (same units), or the :class:`~vrr.errors.SamplingError` it would raise."""
    c = np.ascontiguousarray(coefficients_um, dtype=float).ravel()
    return SamplingPlan(*_plan(c, float(pupil_mm), float(wavelength_nm), float(pixel_arcmin),
                               int(size), float(defocus_d), bool(integrate), max_memory_bytes,
                               aliasing))


def pixel_box_matrix(fine_px: int, period_px: int, size: int, dtype=np.float64) -> np.ndarray:
    """The pixel integration as a matrix: ``B @ I @ B.T`` box-integrates a ``fine_px``-periodic
    intensity I over each of ``size`` output pixels (``period_px`` of them per period) and
    samples it at their centres, exactly (the OTF times the pixel's sinc)."""
    return _box_matrix(int(fine_px), int(period_px), int(size), dtype)
