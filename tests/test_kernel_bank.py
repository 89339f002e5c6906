"""The fast PSF banks (vrr.optics.psf.PsfBank and KernelBank) against straightforward PSFs.

The bank keeps each wavelength's pupil function between slices, applies a defocus as a separable
factor and integrates pixels with box-kernel matrix products; none of that may change a kernel
beyond round-off. References: :func:`vrr.optics.psf.psf_from_coefficients` per PSF, and below a
from-scratch implementation of the recipe as first written (pupil samples listed one by one,
the phase exponentiated in full, a plain P × P FFT, OTF × sinc, folding), sharing only the
sampling plan (period L, pupil spacing, fine-grid factor) with vrr.
"""

import math

import numpy as np
import pytest

import vrr.optics.psf as vpsf
from vrr.color import srgb_channel_weights
from vrr.errors import VrrInputError
from vrr.optics.eye import Eye
from vrr.optics.psf import ARCMIN, KernelBank, PsfBank, psf_from_coefficients
from vrr.wavefront.zernike import wavefront

pytestmark = pytest.mark.filterwarnings("ignore::vrr.optics.psf.TruncationWarning")

#: The simulation benchmark's eye, pupil and pixel (1000 px over 40°: 2.50′).
EYE_FILE = "wavefronts/indiana_60_OD_r00.csv"
PUPIL_MM = 5.0
PITCH_ARCMIN = 2 * math.tan(math.radians(20)) / 1000 / ARCMIN
#: Slices spanning the benchmark's sizes (17–25 px) and wavelengths across the spectrum.
DEFOCI_D = (-1.75, -0.5, 0.0, 0.625)
WAVELENGTHS_NM = (400.0, 550.0, 700.0)
#: float32 kernels: the FFTs run in complex64, so ~1e-7 of the peak is round-off.
SINGLE_TOL = 1e-6
DOUBLE_TOL = 1e-12


@pytest.fixture(scope="module")
def eye():
    return Eye.from_file(EYE_FILE)


def _reference_psf(c, *, pupil_mm, wavelength_nm, pixel_arcmin, size, defocus_d):
    """Pixel-integrated PSF (ISETBio view, sum 1), computed the plain way in float64."""
    L, dx, q, P, h = vpsf.sampling_plan(c, pupil_mm=pupil_mm, wavelength_nm=wavelength_nm,
                                        pixel_arcmin=pixel_arcmin, size=size,
                                        defocus_d=defocus_d)
    r = pupil_mm / 2.0
    xs = np.arange(-h, h + 1) * dx
    X, Y = np.meshgrid(xs, -xs)  # row 0 at +y
    dist = np.hypot(X, Y)
    amp = (dist <= r).astype(float)
    edge = np.abs(dist - r) < 0.75 * dx
    sub = (np.arange(7) - 3) / 7.0 * dx
    sx, sy = np.meshgrid(sub, sub)
    amp[edge] = np.mean(np.hypot(X[edge][:, None] + sx.ravel(),
                                 Y[edge][:, None] + sy.ravel()) <= r, axis=1)
    rows, cols = np.nonzero(amp)
    x, y = X[rows, cols], Y[rows, cols]
    W = wavefront(c, x / r, y / r) + 0.5 * defocus_d * (x * x + y * y)  # µm, mode by mode
    grid = np.zeros((P, P), complex)
    grid[(rows - h) % P, (cols - h) % P] = amp[rows, cols] * np.exp(-2j * np.pi * W
                                                                    / (wavelength_nm * 1e-3))
    intensity = np.abs(np.fft.fft2(grid)) ** 2
    f = np.fft.fftfreq(P, 1.0 / P)
    otf = np.fft.fft2(intensity) * np.outer(np.sinc(f / L), np.sinc(f / L))
    period = np.fft.ifft2(otf).real[::q, ::q]  # box-integrated intensity at the pixel centres
    idx = (np.arange(size) - size // 2) % L
    window = np.clip(period[np.ix_(idx, idx)], 0, None)
    return window / window.sum()


def _peak_error(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


@pytest.mark.parametrize("d", [-1.75, 0.625])
@pytest.mark.parametrize("w", [400.0, 700.0])
def test_psf_from_coefficients_matches_the_plain_recipe(eye, d, w):
    c = eye.coefficients_for(PUPIL_MM, wavelength_nm=w)
    size = 25
    ours = psf_from_coefficients(c, pupil_mm=PUPIL_MM, wavelength_nm=w,
                                 pixel_arcmin=PITCH_ARCMIN, size=size, defocus_d=d)
    ref = _reference_psf(c, pupil_mm=PUPIL_MM, wavelength_nm=w, pixel_arcmin=PITCH_ARCMIN,
                         size=size, defocus_d=d)
    assert _peak_error(ours, ref) < DOUBLE_TOL


def test_matrix_and_spectral_pixel_integration_agree(eye, monkeypatch):
    c = eye.coefficients_for(PUPIL_MM, wavelength_nm=550.0)
    kw = dict(pupil_mm=PUPIL_MM, wavelength_nm=550.0, pixel_arcmin=PITCH_ARCMIN, size=21,
              defocus_d=[-0.5, 0.25], return_energy=True)
    matrix, e_matrix = psf_from_coefficients(c, **kw)
    monkeypatch.setattr(vpsf, "MATRIX_INTEGRATION_MAX_ELEMENTS", 0)  # always the OTF × sinc route
    spectral, e_spectral = psf_from_coefficients(c, **kw)
    assert _peak_error(matrix, spectral) < DOUBLE_TOL
    np.testing.assert_allclose(e_matrix, e_spectral, rtol=1e-12, atol=0)


@pytest.mark.parametrize("precision, tol", [("single", SINGLE_TOL), ("double", DOUBLE_TOL)])
def test_bank_equals_per_psf_results(eye, precision, tol):
    bank = PsfBank(eye, pupil_mm=PUPIL_MM, wavelengths_nm=WAVELENGTHS_NM,
                   pixel_arcmin=PITCH_ARCMIN, view="patient", precision=precision)
    size = bank.required_size(DEFOCI_D)
    # slice by slice, as a render asks: later slices reuse the kept pupil functions
    got = np.stack([bank.psfs([d], size)[0] for d in DEFOCI_D])
    assert got.dtype == np.float64 and got.shape == (len(DEFOCI_D), 3, size, size)
    for i, d in enumerate(DEFOCI_D):
        for k, w in enumerate(WAVELENGTHS_NM):
            ref = psf_from_coefficients(eye.coefficients_for(PUPIL_MM, wavelength_nm=w),
                                        pupil_mm=PUPIL_MM, wavelength_nm=w,
                                        pixel_arcmin=PITCH_ARCMIN, size=size, defocus_d=d,
                                        view="patient", precision="double")
            assert _peak_error(got[i, k], ref) < tol, (d, w)


def test_kernel_bank_equals_weighted_per_psf_kernels(eye):
    weights = srgb_channel_weights(np.asarray(WAVELENGTHS_NM))
    bank = KernelBank(eye, pupil_mm=PUPIL_MM, pixel_arcmin=PITCH_ARCMIN, weights=weights,
                       wavelengths_nm=np.asarray(WAVELENGTHS_NM), lca=True, keep_tilt=False,
                       sce=False, max_memory_bytes=None, workers=-1)
    for d in DEFOCI_D:
        k = bank.kernels(d)
        size = bank.sizes[round(d, 9)]
        assert k.dtype == np.float32 and k.shape == (3, size, size)
        ref = np.stack([psf_from_coefficients(
            eye.coefficients_for(PUPIL_MM, wavelength_nm=w), pupil_mm=PUPIL_MM,
            wavelength_nm=w, pixel_arcmin=PITCH_ARCMIN, size=size, defocus_d=d,
            view="patient", precision="double", aliasing="kernel") for w in WAVELENGTHS_NM])
        ref = np.einsum("cw,wij->cij", weights, ref)
        assert _peak_error(k, ref) < SINGLE_TOL, d


def test_bank_results_do_not_depend_on_request_order_or_cache(eye):
    kw = dict(pupil_mm=PUPIL_MM, wavelengths_nm=WAVELENGTHS_NM, pixel_arcmin=PITCH_ARCMIN,
              precision="single")
    size = 25
    together = PsfBank(eye, **kw).psfs(DEFOCI_D, size)
    tiny = PsfBank(eye, cache_bytes=1, **kw)  # keeps one pupil function at a time
    one_by_one = np.stack([tiny.psfs([d], size)[0] for d in DEFOCI_D[::-1]])[::-1]
    assert len(tiny._fields) == 1
    np.testing.assert_allclose(one_by_one, together, rtol=0, atol=1e-7 * together.max())


def test_kernel_bank_caches_slices_and_switches_precision(eye):
    weights = srgb_channel_weights(np.asarray(WAVELENGTHS_NM))
    args = dict(pupil_mm=PUPIL_MM, pixel_arcmin=PITCH_ARCMIN, weights=weights,
                wavelengths_nm=np.asarray(WAVELENGTHS_NM), lca=True, keep_tilt=False, sce=False,
                max_memory_bytes=None, workers=-1)
    a = KernelBank(eye, **args)
    for d in DEFOCI_D:
        a.kernels(d)
    assert sorted(a.sizes) == sorted(round(d, 9) for d in DEFOCI_D)
    b = KernelBank(eye, **args)
    b.precision = "double"  # what benchmarks/accuracy.py does to study complex128
    for d in DEFOCI_D:
        assert _peak_error(a.kernels(d), b.kernels(d)) < SINGLE_TOL


def test_bank_checks_its_arguments(eye):
    kw = dict(pupil_mm=PUPIL_MM, wavelengths_nm=WAVELENGTHS_NM, pixel_arcmin=PITCH_ARCMIN)
    with pytest.raises(VrrInputError, match="`precision`"):
        PsfBank(eye, precision="half", **kw)
    with pytest.raises(VrrInputError, match="`view`"):
        PsfBank(eye, view="examiner", **kw)
    with pytest.raises(VrrInputError, match="`wavelengths_nm`"):
        PsfBank(eye, pupil_mm=PUPIL_MM, wavelengths_nm=[550.0, np.nan],
                pixel_arcmin=PITCH_ARCMIN)
    bank = PsfBank(eye, **kw)
    with pytest.raises(VrrInputError, match="`defocus_d`"):
        bank.psfs([np.inf], 25)
    with pytest.raises(VrrInputError, match="`size`"):
        bank.psfs([0.0], 0)
    with pytest.raises(VrrInputError, match="`precision`"):
        bank.precision = "quad"


def test_box_matrix_integrates_a_band_limited_intensity_exactly():
    # A cosine of f cycles per period: the box over one pixel (q fine samples) scales it by
    # sinc(f/L) and the pixel centres sample it (B's rows sum to 1) — analytic, no FFT route.
    L, q, size = 9, 6, 9
    P = q * L
    f = 4
    s = np.arange(P)
    intensity = np.outer(np.ones(P), 1.0 + 0.5 * np.cos(2 * np.pi * f * s / P))
    B = vpsf.pixel_box_matrix(P, L, size, np.float64)
    got = B @ intensity @ B.T
    k = np.arange(size) - size // 2
    want = np.outer(np.ones(size), 1.0 + 0.5 * np.sinc(f / L) * np.cos(2 * np.pi * f * k / L))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    # ... and the full period of pixels sums to (L/P)² of the fine samples (the energy rule)
    Bfull = vpsf.pixel_box_matrix(P, L, L, np.float64)
    np.testing.assert_allclose((Bfull @ intensity @ Bfull.T).sum(),
                               (L / P) ** 2 * intensity.sum(), rtol=1e-12, atol=0)



def test_wavefront_gradient_matches_the_mode_by_mode_derivatives(eye):
    # the bank sizes every PSF from these slopes (vrr.optics.psf.required_size)
    from vrr.wavefront.zernike import wavefront, wavefront_gradient

    rng = np.random.default_rng(3)  # seed 3: any points in the unit square
    x, y = rng.uniform(-1, 1, (2, 4, 5, 6))  # n-dimensional input keeps its shape
    for c in (eye.coefficients_um, rng.standard_normal(66)):
        _, gx, gy = wavefront(c, x, y, derivatives=True)
        hx, hy = wavefront_gradient(c, x, y)
        assert hx.shape == x.shape and hy.shape == x.shape
        scale = max(np.abs(gx).max(), np.abs(gy).max())
        np.testing.assert_allclose(hx, gx, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(hy, gy, rtol=0, atol=1e-12 * scale)
    hx, hy = wavefront_gradient(eye.coefficients_um, [0.1, np.nan], [0.2, 0.3])
    assert np.isfinite(hx[0]) and np.isnan(hx[1]) and np.isnan(hy[1])
    assert not np.any(wavefront_gradient([0.0, 0.0], x, y)[0])
