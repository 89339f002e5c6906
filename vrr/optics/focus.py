"""Focus: Strehl ratio, best focus, accommodation, defocus per depth (long: the best-focus search).

Arrays in, numbers out: the through-focus search that finds an eye's best focus, the amplitude of
accommodation (Hofstetter), the accommodation a fixating eye reaches, and the one place where depth
becomes vergence and defocus (``ΔD = A − 1/z``, positive beyond the focus; docs/conventions.md,
"Defocus" and "Focusing").
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import scipy.fft as sfft

from vrr.checks import MAX_ACCOMMODATION_D, MIN_FIXATION_M, PUPIL_MM_RANGE, as_float, number
from vrr.errors import VrrInputError
from vrr.optics.psf import geometric_half_width_mrad
from vrr.optics.stiles_crawford import sce_amplitude
from vrr.wavefront.zernike import ansi_j_to_nm, normalisation, rho2_coefficient, wavefront_grid

#: Default amplitude of accommodation when no age is given, D.
DEFAULT_ACCOMMODATION_MAX_D = 10.0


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


def power_vector(c, pupil_mm, paraxial):
    """Refraction of OSA coefficients ``c`` (µm) over ``pupil_mm`` (mm), D, at the corneal plane.

    Returns the power vector M, J0, J45 and the minus-cylinder sphere, cylinder and axis (degrees,
    in (0, 180]): second order, or with ``paraxial`` the ρ² curvature of every radial order
    (docs/conventions.md, "Refraction").
    """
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


def vergence_d(depth_m) -> np.ndarray:
    """1/z (D, float64) of depths in metres (any shape; ``+inf`` → 0).

    Domain: depths > 0 m or ``+inf``; NaN, 0 or negative raise :class:`~vrr.errors.VrrInputError`.
    """
    z = np.asarray(depth_m, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        bad = ~(z > 0)
    if bad.any():
        raise VrrInputError(f"`depth_m` must be > 0 m (or +inf) everywhere; {int(bad.sum())} "
                            f"values are NaN, 0 or negative (fill missing depth first)")
    with np.errstate(divide="ignore", over="ignore"):
        return 1.0 / z


def defocus_map(depth_m, focus_d) -> np.ndarray:
    """Per-pixel defocus ``ΔD = focus_d − 1/z``, D (float64), the shape of ``depth_m``.

    ``focus_d``: the vergence in focus, D (an eye's accommodation A, a thin lens's 1/z_f).
    Positive ΔD lies beyond the focus (myopic blur).
    """
    return float(focus_d) - vergence_d(depth_m)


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


class AccommodationWarning(UserWarning):
    """The eye cannot accommodate as far as the fixation asks: A is clamped to its amplitude."""


def eye_state(eye, *, pupil_mm, focus_m=None, accommodation_d=None, age_years=None,
              accommodation_max_d=None) -> tuple[float, float | None, float]:
    """Accommodation A (D), the best focus used (D or None) and the amplitude (D) of ``eye``.

    ``eye``: a :class:`vrr.optics.eye.Eye` (its ``best_focus_d`` at ``pupil_mm`` mm, its age).
    ``pupil_mm`` lies within :data:`vrr.checks.PUPIL_MM_RANGE` (0.5–10 mm: any human pupil).

    Exactly one of ``focus_m`` (fixation distance, m, ``inf`` allowed) and ``accommodation_d``
    (D, ≥ 0) is given. The amplitude is ``accommodation_max_d``, else Hofstetter's for
    ``age_years``, else the eye file's age, else 10 D.

    What no eye can do is refused (:class:`~vrr.errors.VrrInputError`): an accommodation or an
    amplitude above :data:`vrr.checks.MAX_ACCOMMODATION_D` (25 D, Hofstetter's maximum amplitude
    at birth), a fixation nearer than :data:`vrr.checks.MIN_FIXATION_M` (its inverse, 4 cm). A
    fixation that asks for more accommodation than the amplitude is met as an eye meets it, with
    A clamped to the amplitude, and an :class:`AccommodationWarning` says so.
    """
    if (focus_m is None) == (accommodation_d is None):
        raise VrrInputError("give exactly one of `focus_m` (--focus-m) and `accommodation_d` "
                            "(--accommodation-d)")
    if age_years is not None and accommodation_max_d is not None:
        raise VrrInputError("give at most one of `age` (--age) and `accommodation_max_d` "
                            "(--accommodation-max-d)")
    lo, hi = PUPIL_MM_RANGE
    number(pupil_mm, "pupil_mm", "mm", minimum=lo, maximum=hi,
           why=f"a human pupil spans about 1.5–9 mm; vrr takes {lo:g}–{hi:g} mm")
    most = MAX_ACCOMMODATION_D
    no_eye = ("no eye accommodates more: a child's amplitude is about 15–20 D, Hofstetter's "
              f"maximum {most:g} D")
    if accommodation_max_d is not None:
        amp = as_float(accommodation_max_d)
        if not (math.isfinite(amp) and amp >= 0):
            raise VrrInputError(f"`accommodation_max_d` must be ≥ 0 D; got {accommodation_max_d}")
        if amp > most:
            raise VrrInputError(f"`accommodation_max_d` must be at most {most:g} D ({no_eye}); "
                                f"got {accommodation_max_d}")
        source = "given"
    elif age_years is not None:
        amp = accommodation_amplitude_d(age_years)
        source = f"Hofstetter's for age {float(age_years):g}"
    elif eye.age_years is not None:
        amp = accommodation_amplitude_d(eye.age_years)
        source = f"Hofstetter's for the eye's age {float(eye.age_years):g}"
    else:
        amp = DEFAULT_ACCOMMODATION_MAX_D
        source = "the default"
    if accommodation_d is not None:
        a = as_float(accommodation_d)
        if not (math.isfinite(a) and a >= 0):
            raise VrrInputError(
                f"`accommodation_d` must be a finite value ≥ 0 D; got {accommodation_d}")
        if a > most:
            raise VrrInputError(f"`accommodation_d` must be at most {most:g} D ({no_eye}); "
                                f"got {accommodation_d}")
        return a, None, amp
    f = as_float(focus_m)
    if not (f > 0) or math.isnan(f):
        raise VrrInputError(
            f"`focus_m` must be a positive distance in metres or inf; got {focus_m}")
    if f < MIN_FIXATION_M:
        raise VrrInputError(
            f"`focus_m` must be at least {MIN_FIXATION_M:g} m: no eye fixates nearer (that "
            f"takes more than {most:g} D of accommodation; {focus_m} m would take "
            f"{1.0 / f:.3g} D); got {focus_m}")
    bf = 0.0 if eye.is_aberration_free else eye.best_focus_d(pupil_mm)
    wanted = bf + 1.0 / f
    if wanted > amp + 1e-9:
        warnings.warn(
            f"fixating {f:g} m takes an accommodation of {wanted:.2f} D, more than the eye's "
            f"amplitude of {amp:g} D ({source}): the eye cannot reach it; A is clamped to "
            f"{amp:g} D", AccommodationWarning, stacklevel=2)
    return min(max(wanted, 0.0), amp), bf, amp


@lru_cache(maxsize=8)
def _pupil_field(coeff_key, pupil_mm, sce_rho, n_across, wavelength_nm):
    """Pupil function A·exp(−2πi·W/λ), the axis (mm) and Σ A on an n × n grid (row 0 = +y), cached.

    The through-focus search multiplies this one field by each defocus's phase factor
    (:func:`_phase`) instead of taking the exponential of W again.
    """
    c = np.frombuffer(coeff_key, dtype=float)
    r = pupil_mm / 2.0
    t = (np.arange(n_across) - (n_across - 1) / 2.0) / (n_across / 2.0)
    X, Y = np.meshgrid(t, -t)
    inside = X * X + Y * Y <= 1.0
    amp = inside.astype(float)
    if sce_rho is not None:
        amp *= sce_amplitude(np.hypot(X, Y) * r, sce_rho)
    W = np.where(inside, wavefront_grid(c, t, -t), 0.0)
    U0 = amp * np.exp((-2j * np.pi / (wavelength_nm * 1e-3)) * W)
    U0.setflags(write=False)
    return U0, t * r, float(amp.sum())


def _samples_across(coefficients_um, pupil_mm, wavelength_nm, defoci=(0.0,), cap=512):
    """Pupil samples across for a phase step < π/2 at the steepest point, at every one of
    ``defoci`` (D): the slope is convex in ΔD, so the ends of a range stand for all of it."""
    g = max(geometric_half_width_mrad(coefficients_um, pupil_mm=pupil_mm, defocus_d=d)
            for d in defoci)
    # phase step < π/2 between samples at the steepest point: dx < λ/(4 g)
    need = 4.0 * g * pupil_mm / (wavelength_nm * 1e-3)
    return int(min(cap, max(96, math.ceil(need))))


@lru_cache(maxsize=1)
def _blas_controller():
    """threadpoolctl's view of the loaded BLAS libraries, found once (a search of the process's
    libraries, tens of ms), imported on first use: ``import vrr`` and reading an eye skip it."""
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def _serial_blas():
    """A context in which BLAS runs on the calling thread (threadpoolctl).

    The zoomed peak search's small complex products (9 × n by n × n) woke OpenBLAS's threads,
    which then spun against the FFT's: 47 ms a product against 0.7 ms on one thread, and a best
    focus of 2.4–18 s instead of 0.3 s on a loaded 2-core machine (issue 13).
    """
    return _blas_controller().limit(limits=1, user_api="blas")


def _phase_vector(defocus_d, axis_mm, wavelength_nm):
    """exp(−iπ·ΔD·x²/λ) along ``axis_mm`` (mm): one axis of the pupil factor of a defocus ΔD (D),
    ΔD·r²/2 µm of wavefront; the factor on the grid is its outer product with itself (rows
    y² = x² on the symmetric grid)."""
    return np.exp((-1j * np.pi * defocus_d / (wavelength_nm * 1e-3)) * axis_mm**2)


def _phase(defocus_d, axis_mm, wavelength_nm):
    """exp(−iπ·ΔD·(x² + y²)/λ) on the grid: :func:`_phase_vector`'s outer product."""
    e = _phase_vector(defocus_d, axis_mm, wavelength_nm)
    return e[:, None] * e[None, :]


def _peak(U0, n, candidates=8):
    """Peak of |DFT(U0)|² (U0: the n × n pupil function).

    FFT on a 2× padded grid, then each of the ``candidates`` brightest coarse samples is refined by
    small matrix DFTs zooming in four times (a speckled PSF has several near-equal maxima).
    """
    return _zoomed_peak(U0, _brightest(U0, n, candidates))


def _padded_fft2(U, pad, workers):
    """The 2-D DFT of ``U`` (…, n, n) zero-padded to pad × pad, in one buffer and pruned: the n
    rows are transformed first, in place, so the second pass skips the pad − n rows of zeros
    (a quarter of the work at 2×) and no padded copy is made."""
    n = U.shape[-1]
    out = np.zeros(U.shape[:-2] + (pad, pad), dtype=U.dtype)
    out[..., :n, :n] = U
    rows = out[..., :n, :]
    done = sfft.fft(rows, axis=-1, workers=workers, overwrite_x=True)
    if done is not rows and not np.shares_memory(done, out):
        rows[...] = done  # scipy.fft may return a new array: keep the buffer's copy
    done = sfft.fft(out, axis=-2, workers=workers, overwrite_x=True)
    return done


def _brightest(U0, n, candidates):
    """Frequencies (cycles per pupil sample) of the ``candidates`` brightest samples of the
    2×-padded FFT of U0, and that grid's spacing."""
    pad = sfft.next_fast_len(2 * n)
    # single precision finds the candidates; their values and the zoom are in double
    F = _padded_fft2(U0.astype(np.complex64), pad, 1)
    inten = F.real**2
    inten += F.imag**2
    flat = inten.ravel()
    top = np.argpartition(flat, -candidates)[-candidates:]
    # With 2× padding every peak has a sample within a quarter of λ/D on each axis, where even
    # the sharpest (Airy) core keeps 72 % of its height: samples under half the brightest lie
    # near no peak that could be the highest, and are not zoomed.
    top = top[flat[top] >= 0.5 * flat[top].max()]
    freqs = np.fft.fftfreq(pad)
    return [(freqs[k // pad], freqs[k % pad]) for k in top], 1.0 / pad


def _zoomed_peak(U0, found, phase=None):
    """The highest |DFT(U0 · phase phaseᵀ)|² near the frequencies ``found`` (from
    :func:`_brightest`): each one zoomed in four times by 9 × 9 matrix DFTs (±1.33 grid steps
    around it in all). ``phase``: a defocus's 1-D pupil factor (:func:`_phase_vector`) folded into
    the DFT rows, so the n × n field is never multiplied (None: no defocus).

    The candidates are zoomed level by level; after the first level (points a quarter of a grid
    step apart, ≤ λ/8D: even the sharpest core keeps 98 % of its height within half of that)
    those below 95 % of the best so far cannot become it and are dropped. The first three levels
    only choose where the next one looks and run in single precision (half the time of double);
    the last level, whose grid holds the third's best point, gives the value in double.
    """
    starts, spacing = found
    idx = np.arange(U0.shape[0])
    e = np.ones(idx.size) if phase is None else phase
    U32 = U0.astype(np.complex64)
    # each level's grid holds its centre, so the first level's best is at least the start's value
    live = [[-math.inf, u, v] for u, v in starts]
    step = spacing
    for level in range(4):
        last = level == 3
        dtype, U = (np.complex128, U0) if last else (np.complex64, U32)
        off = np.linspace(-step, step, 9)
        for cand in live:
            here, u, v = cand
            Er = (np.exp(-2j * np.pi * np.outer(u + off, idx)) * e).astype(dtype, copy=False)
            Ec = (np.exp(-2j * np.pi * np.outer(v + off, idx)) * e).astype(dtype, copy=False)
            Z = np.abs(Er @ U @ Ec.T) ** 2
            i, j = np.unravel_index(np.argmax(Z), Z.shape)
            if Z[i, j] >= here or last:
                cand[:] = [float(Z[i, j]), u + off[i], v + off[j]]
        if level == 0:
            top = max(c[0] for c in live)
            live = [c for c in live if c[0] >= 0.95 * top]
        step /= 4.0
    return max(c[0] for c in live)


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
    d = float(defocus_d)
    n = _samples_across(c, pupil_mm, wavelength_nm, (d,), _max_samples)
    U0, axis, total = _pupil_field(c.tobytes(), float(pupil_mm), sce_rho, n, float(wavelength_nm))
    U = U0 * _phase(d, axis, wavelength_nm) if d else U0
    with _serial_blas():
        return min(1.0, _peak(U, n, _candidates) / total**2)


def best_focus(coefficients_um, *, pupil_mm, wavelength_nm, sce_rho=None):
    """The defocus ΔD (D) that maximises the Strehl ratio of the pupil.

    Scans ΔD around the second-order and paraxial refractions (widened by the defocus equivalent
    of the higher-order RMS) in steps of the depth of focus (λ/14 RMS, Maréchal: a third of the
    aberration-free through-focus peak's half width) or finer than 1/100 of the range, with a
    coarse pupil sampling and the FFT's samples of the PSF (every third step, then the steps
    beside the best ones); ranks the local maxima within 0.8 of the best by the zoomed peak; then
    refines the highest one by Brent's search (parabolic and golden-section steps) to 5·10⁻⁴ D
    with the zoomed peak at full sampling (the peak's candidates found once, at that step).
    """
    c = np.ascontiguousarray(coefficients_um, dtype=float)
    return _best_focus(c.tobytes(), float(pupil_mm), float(wavelength_nm), sce_rho)


#: Pupil samples across (at most) of the coarse through-focus scan, and its PSFs per FFT batch.
SCAN_SAMPLES = 128
SCAN_BATCH = 16
#: Interval (D) to which the refinement (:func:`_brent`) narrows the best focus.
FOCUS_TOLERANCE_D = 5e-4
GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def _scan(U0, axis, total, n, wavelength_nm, defoci):
    """Coarse Strehl (the highest FFT sample of a 2×-padded PSF) at each ΔD of ``defoci`` (D).

    Each field is the pupil function times its defocus's separable factor; the PSFs are
    transformed in batches in single precision (the scan only ranks the steps).
    """
    pad = sfft.next_fast_len(2 * n)
    out = np.empty(len(defoci))
    U32 = U0.astype(np.complex64)
    for s in range(0, len(defoci), SCAN_BATCH):
        k = min(SCAN_BATCH, len(defoci) - s)
        batch = np.empty((k, n, n), dtype=np.complex64)
        for i in range(k):
            e = _phase_vector(defoci[s + i], axis, wavelength_nm).astype(np.complex64)
            np.multiply(U32, e[None, :], out=batch[i])
            batch[i] *= e[:, None]
        F = _padded_fft2(batch, pad, -1)
        # the highest |F|, squared: one pass (half the time of forming |F|² first)
        out[s:s + k] = np.abs(F).reshape(k, -1).max(axis=1).astype(float) ** 2
    return out / total**2


#: Steps of the through-focus scan first taken (every third one), and the share of the best
#: value above which the steps between a taken one and its neighbours are scanned too. Every
#: skipped step lies next to a taken one, and the steps are a third of the aberration-free
#: peak's half width, so a skipped step holds the maximum only next to a taken one within ~10 %
#: of it; 0.8 leaves room for the scan's coarse PSF samples.
SCAN_STRIDE = 3
SCAN_FILL_FRACTION = 0.8


def _through_focus(U0, axis, total, n, wavelength_nm, grid):
    """The coarse Strehl over ``grid`` (D), NaN at the steps that cannot hold the maximum: every
    :data:`SCAN_STRIDE`-th step, then the steps beside those within :data:`SCAN_FILL_FRACTION`
    of the best (the same argmax as the full scan's, for a third to a half of its FFTs)."""
    vals = np.full(grid.size, np.nan)
    taken = np.arange(0, grid.size, SCAN_STRIDE)
    if taken[-1] != grid.size - 1:
        taken = np.append(taken, grid.size - 1)
    vals[taken] = _scan(U0, axis, total, n, wavelength_nm, grid[taken])
    near = taken[vals[taken] >= SCAN_FILL_FRACTION * np.nanmax(vals)]
    fill = np.unique(np.concatenate([near - k for k in range(1, SCAN_STRIDE)]
                                    + [near + k for k in range(1, SCAN_STRIDE)]))
    fill = fill[(fill >= 0) & (fill < grid.size)]
    fill = fill[np.isnan(vals[fill])]
    if fill.size:
        vals[fill] = _scan(U0, axis, total, n, wavelength_nm, grid[fill])
    return vals


@lru_cache(maxsize=64)
def _best_focus(coeff_key, pupil_mm, wavelength_nm, sce_rho):
    # cached: a simulation and its explanation ask for the same eye's best focus more than once
    c = np.frombuffer(coeff_key, dtype=float)
    if not np.any(c[3:] if c.size > 3 else c[:0]):
        return 0.0
    m2 = power_vector(c, pupil_mm, False)["M"]
    mp = power_vector(c, pupil_mm, True)["M"]
    r2 = (pupil_mm / 2.0) ** 2
    n, _m = ansi_j_to_nm(np.arange(c.size))
    hoa = float(np.sqrt(np.sum(c[np.atleast_1d(n) >= 3] ** 2)))
    margin = max(0.75, 2.0 * 4.0 * math.sqrt(3.0) * hoa / r2)
    lo = min(m2, mp) - margin
    hi = max(m2, mp) + margin
    dof = 4.0 * math.sqrt(3.0) * (wavelength_nm * 1e-3 / 14.0) / r2
    step = max(min(0.1, dof), (hi - lo) / 100.0)
    grid = np.arange(lo, hi + step / 2, step)
    n_scan = _samples_across(c, pupil_mm, wavelength_nm, (grid[0], grid[-1]), SCAN_SAMPLES)
    U0, axis, total = _pupil_field(coeff_key, pupil_mm, sce_rho, n_scan, wavelength_nm)
    vals = _through_focus(U0, axis, total, n_scan, wavelength_nm, grid)
    basins = _basins(vals)
    i = basins[0]
    if len(basins) > 1:
        # near-equal peaks (the FFT's samples alone can rank them the wrong way round): each
        # ranked by the zoomed peak on the scan's field where that is as fine as the basin's
        # bracket needs, else at the sampling its refinement would use, from the candidates of
        # its scan field (frequencies per pupil sample scale with 1/n)
        heights = []
        for k in basins:
            n_k = _samples_across(c, pupil_mm, wavelength_nm, _bracket(grid, k), 256)
            if n_k <= n_scan:
                n_k, F0, ax, tot = n_scan, U0, axis, total
            else:
                F0, ax, tot = _pupil_field(coeff_key, pupil_mm, sce_rho, n_k, wavelength_nm)
            starts, spacing = _brightest(U0 * _phase(grid[k], axis, wavelength_nm), n_scan, 3)
            r = n_scan / n_k
            with _serial_blas():
                h = _zoomed_peak(F0, ([(u * r, v * r) for u, v in starts], spacing * r),
                                 _phase_vector(grid[k], ax, wavelength_nm))
            heights.append(h / tot**2)
        i = basins[int(np.argmax(heights))]
    a, b = _bracket(grid, i)
    m = float(grid[i]) if 0 < i < grid.size - 1 else 0.5 * (a + b)
    # refinement: one field at the sampling the bracket's steeper end needs
    n_fine = _samples_across(c, pupil_mm, wavelength_nm, (a, b), 256)
    U0, axis, total = _pupil_field(coeff_key, pupil_mm, sce_rho, n_fine, wavelength_nm)
    with _serial_blas():
        # the bracket spans a step or two of the depth of focus: the peak's candidates found
        # once at its best step are each zoomed at every ΔD tried (no FFT per evaluation)
        found = _brightest(U0 * _phase(m, axis, wavelength_nm), n_fine, 3)
        return _brent(lambda d: _zoomed_peak(U0, found, _phase_vector(d, axis, wavelength_nm)),
                      a, b, m)


#: Local maxima of the scan within this share of its best are ranked by the zoomed peak, and the
#: refinement runs in the highest: the scan's coarse PSF samples alone can rank two near-equal
#: peaks of a strongly aberrated eye the wrong way round (Z₄⁰ = 0.12 µm at 6 mm:
#: −0.12 D, Strehl 0.2315, against +0.09 D, 0.2261).
BASIN_FRACTION = 0.8


def _bracket(grid, i):
    """The scan steps on either side of step ``i`` (D)."""
    return float(grid[max(i - 1, 0)]), float(grid[min(i + 1, grid.size - 1)])


def _basins(vals):
    """Indices of the scan's local maxima (NaN steps skipped) within :data:`BASIN_FRACTION` of
    its best, the best first; maxima two steps or less from a higher one are its own."""
    taken = np.flatnonzero(~np.isnan(vals))
    v = vals[taken]
    top = float(v.max())
    peaks = [int(taken[k]) for k in range(v.size)
             if v[k] >= BASIN_FRACTION * top and (k == 0 or v[k] >= v[k - 1])
             and (k == v.size - 1 or v[k] >= v[k + 1])]
    peaks.sort(key=lambda i: -vals[i])
    kept = []
    for i in peaks:
        if all(abs(i - j) > 2 for j in kept):
            kept.append(i)
    return kept


def _brent(s, a, b, x):
    """Brent's search for the maximum of ``s`` on [a, b] from ``x`` inside it, until the bracket
    is :data:`FOCUS_TOLERANCE_D` wide (Brent 1973, as in Numerical Recipes' ``brent``); returns
    where it is.

    Parabolic steps through the three best points where they fall well inside the bracket, a
    golden-section step where not: near a smooth peak it needs about half the evaluations of the
    golden-section search alone (6–9 against 12–13 on the bundled eyes), to the same tolerance.
    """
    tol = FOCUS_TOLERANCE_D / 4.0  # stops when max(x − a, b − x) ≤ 2·tol
    cg = 1.0 - GOLDEN
    v = w = x
    fx = fv = fw = -s(x)
    d = e = 0.0
    while True:
        xm = 0.5 * (a + b)
        if abs(x - xm) <= 2.0 * tol - 0.5 * (b - a):
            return float(x)
        parabolic = False
        if abs(e) > tol:
            r = (x - w) * (fx - fv)
            q = (x - v) * (fx - fw)
            p = (x - v) * q - (x - w) * r
            q = 2.0 * (q - r)
            if q > 0:
                p = -p
            q = abs(q)
            if abs(p) < abs(0.5 * q * e) and q * (a - x) < p < q * (b - x):
                e, d = d, p / q
                parabolic = True
                if (x + d) - a < 2.0 * tol or b - (x + d) < 2.0 * tol:
                    d = math.copysign(tol, xm - x)
        if not parabolic:
            e = (a - x) if x >= xm else (b - x)
            d = cg * e
        u = x + (d if abs(d) >= tol else math.copysign(tol, d))
        fu = -s(u)
        if fu <= fx:
            if u >= x:
                a = x
            else:
                b = x
            v, w, x = w, x, u
            fv, fw, fx = fw, fx, fu
        else:
            if u < x:
                a = u
            else:
                b = u
            if fu <= fw or w == x:
                v, w, fv, fw = w, u, fw, fu
            elif fu <= fv or v in (x, w):
                v, fv = u, fu
