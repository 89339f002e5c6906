"""Point-spread functions of an aberrated pupil, computed straight onto the requested pixel grid.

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
  is sampled at the pixel centres. Exact, not an oversample-and-bin approximation.

Sampling rules enforced (:class:`~vrr.errors.SamplingError` when a request cannot be met):

- the geometric blur (the spot diagram of 99.5 % of the rays, ±|∇W| including defocus) plus a
  diffraction margin of 2 λ/D on each side must fit in the field ``size × pixel``;
- the wavefront phase changes by less than π between pupil samples;
- at least ``MIN_PUPIL_SAMPLES`` samples span the pupil (a coarser disc is not a disc);
- the FFT buffers fit the memory budget.

Energy: the returned window sums to 1; when it holds less than 99 % of the PSF's energy a
:class:`TruncationWarning` says so (the renormalised kernel is then not the true PSF).
"""

from __future__ import annotations

import math
import warnings
from functools import lru_cache

import numpy as np
import scipy.fft as sfft

from .errors import SamplingError, VrrInputError, check_number
from .zernike import wavefront, wavefront_grid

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

VIEWS = ("isetbio", "patient")
PRECISIONS = {"double": np.complex128, "single": np.complex64}


class TruncationWarning(UserWarning):
    """The PSF window holds less than 99 % of the PSF's energy."""


@lru_cache(maxsize=48)
def _pupil_grid(pupil_mm: float, dx_mm: float, sce_rho: float | None):
    """Samples of a disc of diameter ``pupil_mm`` at spacing ``dx_mm`` (origin on a sample).

    Returns (h, rows, cols, x_mm, y_mm, amplitude, energy_scale) for the samples with non-zero
    amplitude; ``rows``
    and ``cols`` index an (2h + 1)² array with row 0 = +y and column 0 = −x. Edge samples carry the
    fraction of their cell inside the disc (7 × 7 sub-samples), which keeps the edge round.
    """
    r = pupil_mm / 2.0
    h = int(math.ceil(r / dx_mm + 0.5)) + 1
    idx = np.arange(-h, h + 1)
    xs = idx * dx_mm
    X, Y = np.meshgrid(xs, -xs)  # row 0 at +y
    dist = np.hypot(X, Y)
    amp = (dist <= r).astype(float)
    edge = np.abs(dist - r) < 0.75 * dx_mm
    if np.any(edge):
        sub = (np.arange(7) - 3) / 7.0 * dx_mm
        sx, sy = np.meshgrid(sub, sub)
        ex = X[edge][:, None] + sx.ravel()[None, :]
        ey = Y[edge][:, None] + sy.ravel()[None, :]
        amp[edge] = np.mean(np.hypot(ex, ey) <= r, axis=1)
    rows, cols = np.nonzero(amp > 0)
    x = X[rows, cols]
    y = Y[rows, cols]
    f = amp[rows, cols]
    apod = np.ones_like(f) if sce_rho is None else 10.0 ** (-0.5 * sce_rho * (x * x + y * y))
    a = f * apod
    # The grey edge carries the continuous pupil's field at low angles (Σ f·A), but only Σ f²A²
    # of its energy: the rest, the sharp edge's scatter, lies beyond the period. Totals are
    # therefore scaled to the continuous pupil's energy Σ f·A² (this makes the encircled energy
    # of the Airy pattern 83.78 % at any sampling, against ~84.6 % unscaled at 64 samples).
    energy_scale = float(np.sum(f * apod**2) / np.sum(a * a))
    for arr in (rows, cols, x, y, a):
        arr.setflags(write=False)
    return h, rows, cols, x, y, a, energy_scale


@lru_cache(maxsize=48)
def _wavefront_on_grid(coeff_key: bytes, pupil_mm: float, dx_mm: float, sce_rho):
    c = np.frombuffer(coeff_key, dtype=float)
    h, rows, cols, x, y, a, _ = _pupil_grid(pupil_mm, dx_mm, sce_rho)
    t = np.arange(-h, h + 1) * dx_mm / (pupil_mm / 2.0)
    # separable evaluation (exact Chebyshev form): ~10× faster than mode by mode at order 10
    W = wavefront_grid(c, t, -t)[rows, cols]
    W.setflags(write=False)
    return W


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
    _, gx, gy = wavefront(c, x, y, derivatives=True)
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
    return float(np.quantile(g[:n_area], fraction))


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


def _plan(coefficients_um, pupil_mm, wavelength_nm, pixel_arcmin, size, defocus_d, integrate,
          max_memory_bytes):
    """Choose the period L (pixels), the pupil spacing and the fine-grid factor q for one PSF."""
    a = pixel_arcmin * ARCMIN
    lam_mm = wavelength_nm * 1e-6
    g = geometric_half_width_mrad(coefficients_um, pupil_mm=pupil_mm, defocus_d=defocus_d) * 1e-3
    g_spot = geometric_half_width_mrad(coefficients_um, pupil_mm=pupil_mm, defocus_d=defocus_d,
                                       fraction=SPOT_FRACTION) * 1e-3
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
    need_bytes = 48 * P * P + 40 * mp * mp
    budget = DEFAULT_MAX_MEMORY_BYTES if max_memory_bytes is None else max_memory_bytes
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
                          precision="double"):
    """PSF(s) of a pupil with the given aberrations, on an N×N grid, each summing to 1.

    Parameters
    ----------
    coefficients_um : array_like
        OSA coefficients (µm, j from 0) over *this* pupil, at *this* wavelength (rescaling, tilt
        policy and chromatic defocus are the caller's: see :meth:`vrr.eye.Eye.psf`).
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

    Returns
    -------
    ndarray, float64, shape (N, N) or (len(defocus_d), N, N)
        Dimensionless, non-negative, each PSF summing to 1.
    """
    c = np.ascontiguousarray(coefficients_um, dtype=float).ravel()
    if not np.all(np.isfinite(c)):
        raise VrrInputError("`coefficients_um` must be finite numbers (µm); got NaN or inf")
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
    if sce_rho is not None:
        sce_rho = float(sce_rho)
        if not (math.isfinite(sce_rho) and sce_rho >= 0):
            raise VrrInputError(f"`sce_rho` must be ≥ 0 mm⁻²; got {sce_rho}")
    dd = np.asarray(defocus_d, dtype=float)
    if not np.all(np.isfinite(dd)):
        raise VrrInputError(f"`defocus_d` must be finite diopters; got {defocus_d}")
    flat = dd.ravel()
    out = np.empty((flat.size, size, size))
    energy = np.empty(flat.size)
    key = c.tobytes()
    for i, d in enumerate(flat):
        L, dx, q, P, h = _plan(c, pupil_mm, wavelength_nm, pixel_arcmin, size, d, integrate,
                               max_memory_bytes)
        out[i], energy[i] = _one_psf(key, pupil_mm, wavelength_nm, size, float(d), sce_rho,
                                     L, dx, q, P, h, integrate, workers,
                                     PRECISIONS[precision])
    low = energy < TRUNCATION_LIMIT
    if np.any(low):
        warnings.warn(
            f"PSF window {size} × {pixel_arcmin:g}′ holds only {energy[low].min():.1%} of the "
            "energy; the renormalised kernel is not the true PSF (use a larger size)",
            TruncationWarning, stacklevel=2)
    if view == "patient":
        out = out[:, ::-1, :]
    out = np.ascontiguousarray(out.reshape(dd.shape + (size, size)))
    if return_energy:
        return out, energy.reshape(dd.shape)
    return out


def _one_psf(key, pupil_mm, wavelength_nm, size, defocus_d, sce_rho, L, dx, q, P, h, integrate,
             workers, ctype=np.complex128):
    _, rows, cols, x, y, amp, energy_scale = _pupil_grid(pupil_mm, dx, sce_rho)
    W = _wavefront_on_grid(key, pupil_mm, dx, sce_rho)
    lam_um = wavelength_nm * 1e-3
    # ΔD·(x² + y²)/2 µm is the defocus term c₂⁰ += ΔD·r²/(4√3), less its piston.
    phase = (-2.0 * np.pi / lam_um) * (W + 0.5 * defocus_d * (x * x + y * y))
    values = (amp * np.exp(1j * phase)).astype(ctype, copy=False)
    mp = 2 * h + 1
    workers = -1 if workers is None else workers
    idx = np.arange(size) - size // 2
    # The origin sample goes to index 0 (ifftshift convention), negative offsets wrap.
    if not integrate:
        # Period of L pixels: fold the pupil onto L × L (the DFT of a wider grid aliases, exactly)
        # by summing the samples that share an index mod L (bincount: no wide buffer, no roll).
        flat = ((rows - h) % P) * P + (cols - h) % P
        folded = np.bincount(flat, weights=values.real, minlength=P * P).astype(ctype)
        folded += 1j * np.bincount(flat, weights=values.imag, minlength=P * P)
        U = sfft.fft2(folded.reshape(P, P), workers=workers, overwrite_x=True)
        period = U.real**2
        period += U.imag**2
        window = period[np.ix_(idx % P, idx % P)]
    else:
        # Pruned 2-D FFT: only the mp pupil rows are transformed along x.
        part = np.zeros((mp, P), dtype=ctype)
        part[rows, (cols - h) % P] = values
        full = np.zeros((P, P), dtype=ctype)
        full[(np.arange(mp) - h) % P] = sfft.fft(part, axis=1, workers=workers)
        U = sfft.fft(full, axis=0, workers=workers, overwrite_x=True)
        del full, part
        intensity = U.real**2
        intensity += U.imag**2
        del U
        # P ≥ 2·mp − 1 holds the whole OTF unaliased; the pixel box multiplies it by sinc(f/L).
        # Sampling the box-averaged intensity at pixel centres (every q-th fine sample) folds the
        # spectrum's rows by q; the columns are inverted at full length and then decimated.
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


def psf_bank(eye, *, pupil_mm, defocus_d, wavelengths_nm, pixel_arcmin, size=None, lca=True,
             keep_tilt=False, sce=False, view="isetbio", integrate=True, **kwargs):
    """PSFs of an eye for every defocus × wavelength, on one common grid.

    Parameters
    ----------
    eye : vrr.eye.Eye
    pupil_mm : float
        Pupil diameter, mm (≤ the measured pupil).
    defocus_d : array_like, shape (n_d,)
        Added defocus values ΔD, D.
    wavelengths_nm : array_like, shape (n_w,)
        Wavelengths, nm; each gets the eye's chromatic defocus re its data wavelength (``lca``).
    pixel_arcmin : float
        Pixel pitch, arcmin.
    size : int, optional
        Pixels per side; by default the smallest odd size that holds every PSF of the bank with
        its diffraction tail (:data:`TAIL_MARGIN`).
    lca, keep_tilt, sce, view, integrate
        As for :meth:`vrr.eye.Eye.psf`.

    Returns
    -------
    ndarray, float64, shape (n_d, n_w, size, size)
        Each PSF sums to 1. The loop runs over wavelengths outside and defocus inside, so each
        wavelength's pupil grid and wavefront are built once.
    """
    from .stiles_crawford import sce_rho

    dd = np.atleast_1d(np.asarray(defocus_d, dtype=float))
    wl = np.atleast_1d(np.asarray(wavelengths_nm, dtype=float))
    coeffs = [eye.coefficients_for(pupil_mm, wavelength_nm=w, lca=lca, keep_tilt=keep_tilt)
              for w in wl]
    if size is None:
        size = max(required_size(c, pupil_mm=pupil_mm, wavelength_nm=w, pixel_arcmin=pixel_arcmin,
                                 defocus_d=d, margin=TAIL_MARGIN)
                   for c, w in zip(coeffs, wl, strict=True) for d in dd)
    out = np.empty((dd.size, wl.size, size, size))
    for k, (c, w) in enumerate(zip(coeffs, wl, strict=True)):
        out[:, k] = psf_from_coefficients(
            c, pupil_mm=pupil_mm, wavelength_nm=w, pixel_arcmin=pixel_arcmin, size=size,
            defocus_d=dd, sce_rho=sce_rho(w) if sce else None, view=view, integrate=integrate,
            **kwargs)
    return out


def channel_psfs(eye, *, pupil_mm, defocus_d, pixel_arcmin, size=None, weights=None,
                 wavelengths_nm=None, **kwargs):
    """Per-colour-channel PSFs: the bank weighted over wavelength by the channel sensitivities.

    Parameters
    ----------
    eye, pupil_mm, defocus_d, pixel_arcmin, size
        As for :func:`psf_bank`.
    weights : array_like, shape (n_channels, n_w), optional
        Weight of each wavelength in each channel, rows summing to 1. Default: linear-sRGB
        sensitivities (:func:`vrr.color.srgb_channel_weights`) over 400–700 nm in 10 nm steps.
    wavelengths_nm : array_like, shape (n_w,), optional
        The wavelengths the weights refer to, nm.

    Returns
    -------
    ndarray, float64, shape (n_d, n_channels, size, size)
        Each channel's PSF sums to 1.
    """
    from .color import CHANNEL_WAVELENGTHS_NM, srgb_channel_weights

    wl = CHANNEL_WAVELENGTHS_NM if wavelengths_nm is None else np.asarray(wavelengths_nm, float)
    w = srgb_channel_weights(wl) if weights is None else np.asarray(weights, dtype=float)
    if w.ndim != 2 or w.shape[1] != wl.size or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise VrrInputError(f"`weights` must be non-negative, shape (channels, {wl.size}); "
                            f"got shape {w.shape}")
    w = w / w.sum(axis=1, keepdims=True)
    bank = psf_bank(eye, pupil_mm=pupil_mm, defocus_d=defocus_d, wavelengths_nm=wl,
                    pixel_arcmin=pixel_arcmin, size=size, **kwargs)
    return np.einsum("cw,dwij->dcij", w, bank)
