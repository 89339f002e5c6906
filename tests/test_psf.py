"""PSF physics: Airy pattern, defocus Strehl, pixel integration, orientation, sampling rules."""

import math
import warnings

import numpy as np
import pytest

from vrr.color import CHANNEL_WAVELENGTHS_NM, srgb_channel_weights
from vrr.errors import SamplingError, VrrInputError
from vrr.optics.chromatic import lca_defocus_d, thibos_lca
from vrr.optics.eye import Eye
from vrr.optics.focus import defocus_coefficient_um, strehl_ratio
from vrr.optics.psf import (
    ARCMIN,
    KernelBank,
    PsfBank,
    TruncationWarning,
    psf,
    psf_from_coefficients,
    required_size,
)

PERFECT = np.zeros(1)

# Most tests use small windows on purpose; the truncation report has its own test.
pytestmark = pytest.mark.filterwarnings("ignore::vrr.optics.psf.TruncationWarning")


def _first_zero_arcmin(profile, pitch):
    """First minimum of a radial profile, refined by a parabola through the three samples."""
    i = next(k for k in range(1, profile.size - 1)
             if profile[k] <= profile[k - 1] and profile[k] <= profile[k + 1])
    a, b, c = profile[i - 1], profile[i], profile[i + 1]
    return (i + 0.5 * (a - c) / (a - 2 * b + c)) * pitch


def test_airy_first_zero_at_3mm_550nm():
    pitch = 0.01
    psf = psf_from_coefficients(PERFECT, pupil_mm=3.0, wavelength_nm=550.0, pixel_arcmin=pitch,
                                size=301, integrate=False)
    c = 301 // 2
    expected = 1.21967 * 550e-9 / 3e-3 / ARCMIN  # 0.7687′
    assert expected == pytest.approx(0.7687, abs=1e-4)
    for profile in (psf[c, c:], psf[c:, c], psf[c, c::-1]):
        assert _first_zero_arcmin(profile, pitch) == pytest.approx(expected, rel=2e-3)


def test_airy_encircled_energy_inside_first_zero():
    # A field of ±16′ (≈ 21 first-zero radii) holds ~99 % of the energy; the window's own share
    # is known exactly (return_energy), so the encircled energy is that of the whole PSF.
    pitch = 0.04
    n = 801
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TruncationWarning)
        psf, frac = psf_from_coefficients(PERFECT, pupil_mm=3.0, wavelength_nm=550.0,
                                          pixel_arcmin=pitch, size=n, return_energy=True)
    c = n // 2
    yy, xx = np.mgrid[:n, :n] - c
    r = np.hypot(xx, yy) * pitch
    ee = psf[r <= 0.7687].sum() * frac
    assert ee == pytest.approx(0.838, abs=0.001)
    # the window itself: analytic 0.9928 (Airy over this square); a 64-sample pupil is 0.35 % low
    assert frac == pytest.approx(0.9928, abs=0.005)


def test_airy_profile_matches_bessel_formula():
    from scipy.special import j1

    pitch = 0.02
    psf = psf_from_coefficients(PERFECT, pupil_mm=3.0, wavelength_nm=550.0, pixel_arcmin=pitch,
                                size=201, integrate=False)
    c = 100
    v = np.pi * 3e-3 * (np.arange(201) - c) * pitch * ARCMIN / 550e-9
    with np.errstate(invalid="ignore", divide="ignore"):
        airy = np.where(v == 0, 1.0, (2 * j1(v) / v) ** 2)
    np.testing.assert_allclose(psf[c] / psf[c, c], airy, atol=2e-4)


@pytest.mark.parametrize("c20", [0.01, 0.03, 0.05, 0.07])
def test_pure_defocus_strehl_is_sinc_squared(c20):
    x = 2 * math.sqrt(3) * math.pi * c20 / 0.55
    expected = (math.sin(x) / x) ** 2
    c = np.zeros(5)
    c[4] = c20
    assert strehl_ratio(c, pupil_mm=6.0, wavelength_nm=550.0) == pytest.approx(expected, rel=0.01)
    # the same through an added defocus in diopters
    d = c20 * 4 * math.sqrt(3) / 9.0
    s = strehl_ratio(PERFECT, pupil_mm=6.0, wavelength_nm=550.0, defocus_d=d)
    assert s == pytest.approx(expected, rel=0.01)


def test_defocus_strehl_from_the_psf_arrays():
    # The PSF's on-axis value relative to the perfect eye's, point-sampled on a field holding
    # both PSFs whole, is the Strehl ratio.
    c20 = 0.04
    kw = dict(pupil_mm=3.0, wavelength_nm=550.0, pixel_arcmin=0.05, size=513, integrate=False,
              return_energy=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TruncationWarning)
        p0, e0 = psf_from_coefficients(PERFECT, **kw)
        c = np.zeros(5)
        c[4] = c20
        p1, e1 = psf_from_coefficients(c, **kw)
    x = 2 * math.sqrt(3) * math.pi * c20 / 0.55
    ratio = (p1[256, 256] * e1) / (p0[256, 256] * e0)
    assert ratio == pytest.approx((math.sin(x) / x) ** 2, rel=0.01)


def test_pixel_integrated_centre_at_1arcmin_6mm():
    psf = psf_from_coefficients(PERFECT, pupil_mm=6.0, wavelength_nm=550.0, pixel_arcmin=1.0,
                                size=65)
    assert psf[32, 32] == pytest.approx(0.88, abs=0.01)
    point = psf_from_coefficients(PERFECT, pupil_mm=6.0, wavelength_nm=550.0, pixel_arcmin=1.0,
                                  size=65, integrate=False)
    assert point[32, 32] > 0.99


def test_pixel_integration_equals_binned_fine_psf():
    eye = Eye.from_file("wavefronts/isetbio_eye2.csv")
    c = eye.coefficients_for(3.0)
    coarse = psf_from_coefficients(c, pupil_mm=3.0, wavelength_nm=550.0, pixel_arcmin=1.0,
                                   size=15)
    fine = psf_from_coefficients(c, pupil_mm=3.0, wavelength_nm=550.0, pixel_arcmin=1.0 / 9,
                                 size=15 * 9, integrate=True)
    binned = fine.reshape(15, 9, 15, 9).sum(axis=(1, 3))
    np.testing.assert_allclose(coarse, binned / binned.sum(), atol=2e-4)


@pytest.mark.parametrize("size", [31, 32])
def test_non_negative_and_centred_at_n_over_2(size):
    psf = psf_from_coefficients(PERFECT, pupil_mm=4.0, wavelength_nm=550.0, pixel_arcmin=0.5,
                                size=size)
    assert psf.shape == (size, size) and psf.dtype == np.float64
    assert psf.min() >= 0
    assert np.unravel_index(np.argmax(psf), psf.shape) == (size // 2, size // 2)


def _centroid(psf):
    yy, xx = np.mgrid[: psf.shape[0], : psf.shape[1]]
    return (psf * yy).sum() - psf.shape[0] // 2, (psf * xx).sum() - psf.shape[1] // 2


def test_tilt_directions_isetbio_and_patient_views():
    # 1 µm of x-tilt over 6 mm: slope 2c/r = 0.667 mrad = 2.29′.
    shift = 2 * 1.0 / 3.0 * 1e-3 / ARCMIN
    kw = dict(pupil_mm=6.0, wavelength_nm=550.0, pixel_arcmin=0.25, size=81, keep_tilt=True)
    x_tilt = Eye(np.array([0, 0, 1.0]), 6.0, 550.0)
    y_tilt = Eye(np.array([0, 1.0, 0]), 6.0, 550.0)
    for view, row_sign in (("isetbio", +1), ("patient", -1)):
        dr, dc = _centroid(psf(x_tilt, view=view, **kw))
        assert dc == pytest.approx(-shift / 0.25, rel=0.02)  # towards column 0 in both views
        assert abs(dr) < 1e-6
        dr, dc = _centroid(psf(y_tilt, view=view, **kw))
        assert dr == pytest.approx(row_sign * shift / 0.25, rel=0.02)
        assert abs(dc) < 1e-6
    # tilt is dropped by default
    dr, dc = _centroid(psf(x_tilt, pupil_mm=6.0, wavelength_nm=550.0, pixel_arcmin=0.25, size=81))
    assert abs(dr) < 1e-6 and abs(dc) < 1e-6


def test_patient_view_is_rows_reversed():
    eye = Eye.from_file("wavefronts/isetbio_eye3.csv")
    kw = dict(pupil_mm=4.0, wavelength_nm=550.0, pixel_arcmin=1.0, size=41)
    np.testing.assert_array_equal(psf(eye, view="patient", **kw), psf(eye, **kw)[::-1])


def test_lca_values_and_sign():
    assert thibos_lca(400.0, 550.0) == pytest.approx(-1.5217, abs=1e-4)
    assert thibos_lca(700.0, 550.0) == pytest.approx(0.5822, abs=1e-4)
    assert lca_defocus_d(450.0, 550.0) == pytest.approx(0.7994, abs=1e-4)
    assert thibos_lca(555.0, 555.0) == 0.0
    with pytest.raises(VrrInputError, match="wavelength_nm"):
        thibos_lca(np.nan)


def test_lca_enters_as_myopic_defocus():
    eye = Eye.aberration_free()
    kw = dict(pupil_mm=3.0, pixel_arcmin=0.5, size=41)
    blue = psf(eye, wavelength_nm=450.0, **kw)
    same = psf(eye, wavelength_nm=450.0, lca=False, defocus_d=lca_defocus_d(450.0, 555.0), **kw)
    np.testing.assert_allclose(blue, same, atol=1e-12)
    assert psf(eye, wavelength_nm=555.0, **kw)[20, 20] > blue[20, 20]


def test_defocus_coefficient():
    assert defocus_coefficient_um(1.0, 6.0) == pytest.approx(9 / (4 * math.sqrt(3)))


def test_field_too_small_is_a_clear_error():
    with pytest.raises(SamplingError, match=r"`size` 33 × 1′ cannot hold .* use size ≥ \d+"):
        psf_from_coefficients(PERFECT, pupil_mm=6.0, wavelength_nm=550.0, pixel_arcmin=1.0,
                              size=33, defocus_d=4.0)
    n = required_size(PERFECT, pupil_mm=6.0, wavelength_nm=550.0, pixel_arcmin=1.0, defocus_d=4.0)
    assert n % 2 == 1 and n >= 6e-3 * 4 / ARCMIN  # the 82.5′ geometric blur
    psf_from_coefficients(PERFECT, pupil_mm=6.0, wavelength_nm=550.0, pixel_arcmin=1.0, size=n,
                          defocus_d=4.0)


def test_memory_budget_is_a_clear_error():
    with pytest.raises(SamplingError, match="over the budget"):
        psf_from_coefficients(PERFECT, pupil_mm=8.0, wavelength_nm=550.0, pixel_arcmin=1.0,
                              size=601, defocus_d=10.0, max_memory_bytes=2**20)


def test_truncation_is_reported():
    with pytest.warns(TruncationWarning, match="holds only"):
        psf_from_coefficients(PERFECT, pupil_mm=2.0, wavelength_nm=550.0, pixel_arcmin=0.5,
                              size=9)


@pytest.mark.parametrize(("name", "value"), [("pupil_mm", -1.0), ("wavelength_nm", np.nan),
                                             ("pixel_arcmin", 0.0), ("size", 0),
                                             ("size", 2.5), ("view", "sideways")])
def test_bad_parameters_name_themselves(name, value):
    kw = dict(pupil_mm=3.0, wavelength_nm=550.0, pixel_arcmin=1.0, size=11, view="isetbio")
    kw[name] = value
    with pytest.raises(VrrInputError, match=name):
        psf_from_coefficients(PERFECT, **kw)


def test_nan_coefficients_rejected():
    with pytest.raises(VrrInputError, match="finite"):
        psf_from_coefficients(np.array([0, 0, 0, np.nan]), pupil_mm=3.0, wavelength_nm=550.0,
                              pixel_arcmin=1.0, size=11)


def test_bank_matches_single_psfs_and_batches():
    eye = Eye.from_file("wavefronts/isetbio_eye4.csv")
    d = np.array([-0.5, 0.0, 0.75])
    wl = np.array([450.0, 600.0])
    bank = PsfBank(eye, pupil_mm=4.0, wavelengths_nm=wl, pixel_arcmin=1.0).psfs(d, 45)
    assert bank.shape == (3, 2, 45, 45)
    one = psf(eye, pupil_mm=4.0, wavelength_nm=600.0, pixel_arcmin=1.0, size=45, defocus_d=0.75)
    np.testing.assert_allclose(bank[2, 1], one, atol=1e-14)
    batched = psf(eye, pupil_mm=4.0, wavelength_nm=450.0, pixel_arcmin=1.0, size=45, defocus_d=d)
    np.testing.assert_allclose(bank[:, 0], batched, atol=1e-14)


def test_channel_kernels_are_their_spectra_weighted_and_blue_is_widest():
    eye = Eye.aberration_free()
    wl = CHANNEL_WAVELENGTHS_NM
    weights = srgb_channel_weights(wl)
    bank = KernelBank(eye, pupil_mm=4.0, pixel_arcmin=1.0, weights=weights, wavelengths_nm=wl,
                      precision="double")
    ch = bank.kernels(0.0)
    assert ch.shape[0] == 3 and ch.dtype == np.float32
    # each channel is the weighted sum of the single-wavelength PSFs (patient view, same size)
    n = ch.shape[-1]
    green = sum(w * psf(eye, pupil_mm=4.0, wavelength_nm=lam, pixel_arcmin=1.0, size=n,
                        view="patient", aliasing="kernel")
                for w, lam in zip(weights[1], wl, strict=True))
    np.testing.assert_allclose(ch[1], green, rtol=0, atol=1e-6)
    c = n // 2
    peaks = ch[:, c, c]
    assert peaks[1] > peaks[0] > peaks[2]  # green sharpest (555 nm focus), blue most defocused


def test_sce_apodisation_widens_the_core_slightly():
    eye = Eye.aberration_free()
    kw = dict(pupil_mm=6.0, wavelength_nm=555.0, pixel_arcmin=0.2, size=41, integrate=False)
    assert psf(eye, sce=True, **kw)[20, 20] < psf(eye, **kw)[20, 20]
