"""Hard cases: huge defocus, tiny and huge pupils, extreme wavelengths, high orders, broken input.

Each test is named for what it proves. Right answers or one clear error, never NaN or garbage.
"""

import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vrr.errors import SamplingError, VrrInputError
from vrr.methods.slices import simulate
from vrr.optics.eye import Eye
from vrr.optics.psf import ARCMIN, TruncationWarning, psf_from_coefficients, required_size
from vrr.optics.psf import psf as eye_psf
from vrr.scenes.scene import scene_from_arrays
from vrr.wavefront.coefficients import read_coefficients

PERFECT = np.zeros(1)


def _scene(rgb, depth, pitch_arcmin=4.0):
    rgb = np.asarray(rgb, np.float32)
    if rgb.ndim == 2:
        rgb = rgb[..., None]
    return scene_from_arrays(rgb, np.asarray(depth, np.float32),
                             pixel_pitch_rad=pitch_arcmin * ARCMIN)


@pytest.mark.parametrize("defocus_d", [-20.0, 20.0])
def test_20_diopters_at_8mm_keeps_a_uniform_scene_uniform_without_wrap_around(defocus_d):
    # The blur (8 mm × 20 D = 160 mrad = 550′) is far wider than the 24 px × 4′ image.
    a = 1.0 if defocus_d > 0 else 21.0  # plane at 1 m: ΔD = A − 1
    rgb = np.full((24, 24, 1), 0.7)
    img = simulate(_scene(rgb, np.ones((24, 24))), None, pupil_mm=8.0, accommodation_d=a,
                   monochromatic_nm=555.0, lca=False)
    np.testing.assert_allclose(img, 0.7, atol=1e-5)
    # and a step edge is blurred, not wrapped: the left half dark, the right bright
    rgb = np.zeros((24, 24, 1))
    rgb[:, 12:] = 1.0
    img = simulate(_scene(rgb, np.ones((24, 24))), None, pupil_mm=8.0, accommodation_d=a,
                   monochromatic_nm=555.0, lca=False)
    row = img[12, :, 0]
    assert np.all(np.diff(row) >= -1e-6)  # monotonic across the frame: nothing wrapped in
    assert 0.3 < row.mean() < 0.7


def test_20_diopters_psf_refuses_a_small_memory_budget_clearly():
    with pytest.raises(SamplingError, match="over the budget"):
        psf_from_coefficients(PERFECT, pupil_mm=8.0, wavelength_nm=550.0, pixel_arcmin=4.0,
                              size=151, defocus_d=20.0, max_memory_bytes=64 * 2**20)


@pytest.mark.filterwarnings("ignore::vrr.optics.psf.TruncationWarning")  # a core crop, on purpose
def test_one_mm_pupil_is_diffraction_limited():
    # Airy first zero 1.22 λ/D = 2.3′ at 1 mm, 550 nm; defocus of 0.5 D hardly matters there
    psf = psf_from_coefficients(PERFECT, pupil_mm=1.0, wavelength_nm=550.0, pixel_arcmin=0.2,
                                size=121, integrate=False)
    row = psf[60, 60:]
    first_min = next(i for i in range(1, 60) if row[i] <= row[i - 1] and row[i] <= row[i + 1])
    assert first_min * 0.2 == pytest.approx(1.21967 * 550e-9 / 1e-3 / ARCMIN, abs=0.2)
    near = psf_from_coefficients(PERFECT, pupil_mm=1.0, wavelength_nm=550.0, pixel_arcmin=0.2,
                                 size=121, integrate=False, defocus_d=0.5)
    assert near[60, 60] > 0.9 * psf[60, 60]


@pytest.mark.parametrize("pupil", [0.5, 1.0, 2.0])
@pytest.mark.filterwarnings("ignore::vrr.optics.psf.TruncationWarning")
def test_pupils_rescaled_down_to_half_a_millimetre(pupil):
    eye = Eye.from_file("wavefronts/isetbio_eye1.csv")
    small = eye.at_pupil(pupil)
    assert np.all(np.isfinite(small.coefficients_um))
    assert small.hoa_rms_um() < eye.hoa_rms_um()  # aberrations shrink with the pupil
    psf = eye_psf(eye, pupil_mm=pupil, wavelength_nm=550.0, pixel_arcmin=1.0, size=41)
    assert np.all(np.isfinite(psf)) and psf.sum() == pytest.approx(1.0)
    assert eye.strehl(pupil) > 0.5  # a tiny pupil is nearly perfect


@pytest.mark.parametrize("wavelength", [380.0, 450.0, 700.0, 780.0])
def test_wavelengths_380_to_780_nm(wavelength):
    eye = Eye.from_file("wavefronts/indiana_60_OD_r00.csv")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TruncationWarning)
        psf = eye_psf(eye, pupil_mm=3.0, wavelength_nm=wavelength, pixel_arcmin=1.0, size=61)
    assert np.all(np.isfinite(psf)) and psf.min() >= 0
    assert psf.sum() == pytest.approx(1.0)


def test_order_10_and_keratoconus_obey_sampling_or_say_which_limit():
    for name in ("isetbio_eye5.csv", "case_keratoconus_like.csv"):
        eye = Eye.from_file(f"wavefronts/{name}")
        c = eye.coefficients_for(6.0)
        n = required_size(c, pupil_mm=6.0, wavelength_nm=550.0, pixel_arcmin=1.0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TruncationWarning)
            psf = eye_psf(eye, pupil_mm=6.0, wavelength_nm=550.0, pixel_arcmin=1.0, size=n)
        assert np.all(np.isfinite(psf)) and psf.sum() == pytest.approx(1.0)
        with pytest.raises(SamplingError, match=rf"use size ≥ {n}\b"):
            eye_psf(eye, pupil_mm=6.0, wavelength_nm=550.0, pixel_arcmin=1.0, size=n - 8)


def test_single_and_double_precision_agree():
    eye = Eye.from_file("wavefronts/case_astigmat.csv")
    kw = dict(pupil_mm=5.0, wavelength_nm=550.0, pixel_arcmin=1.0, size=91, defocus_d=0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TruncationWarning)
        double = eye_psf(eye, **kw)
        single = eye_psf(eye, precision="single", **kw)
    assert double.dtype == single.dtype == np.float64
    np.testing.assert_allclose(single, double, atol=1e-6 * double.max())


def test_repeated_runs_are_bit_identical():
    rng = np.random.default_rng(0)
    s = _scene(rng.uniform(0, 1, (20, 20, 3)), rng.uniform(0.3, 3, (20, 20)))
    eye = Eye.from_file("wavefronts/isetbio_eye3.csv")
    a = simulate(s, eye, pupil_mm=4.0, focus_m=1.0)
    b = simulate(s, eye, pupil_mm=4.0, focus_m=1.0)
    assert a.tobytes() == b.tobytes()


def test_no_ringing_outside_the_input_range():
    # a hard black/white checkerboard at mixed depths: FFT ringing must not escape [0, 1]
    cb = (np.indices((32, 32)).sum(axis=0) // 4 % 2).astype(np.float32)
    depth = np.where(np.arange(32)[None, :] < 16, 0.5, 3.0) * np.ones((32, 1))
    img = simulate(_scene(np.repeat(cb[..., None], 3, axis=2), depth), None, pupil_mm=6.0,
                   focus_m=1.0)
    assert img.min() >= -1e-6 and img.max() <= 1.0 + 1e-6


# ---- property-based: broken input gives a valid result or one clear error ----------------------

@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=400))
def test_any_bytes_as_a_coefficient_file(tmp_path, data):
    path = tmp_path / "eye.csv"
    path.write_bytes(data)
    try:
        rec = read_coefficients(path)
    except VrrInputError as exc:
        msg = str(exc)
        assert "\n" not in msg and str(path) in msg
    else:
        assert np.all(np.isfinite(rec.coefficients_um))


@settings(max_examples=25, deadline=None)
@given(h=st.integers(1, 6), w=st.integers(1, 6), c=st.sampled_from([1, 3, 4]),
       dtype=st.sampled_from([np.float32, np.float64, np.uint8, np.int16]),
       nan_mask=st.integers(0, 2**12), depth_kind=st.sampled_from(["ok", "nan", "zero", "inf"]))
def test_any_scene_shape_dtype_or_nan_pattern(h, w, c, dtype, nan_mask, depth_kind):
    rgb = (np.arange(h * w * c).reshape(h, w, c) % 7).astype(dtype)
    depth = np.ones((h, w))
    if depth_kind != "ok":
        bad = {"nan": np.nan, "zero": 0.0, "inf": np.inf}[depth_kind]
        flat = depth.ravel()
        for i in range(flat.size):
            if nan_mask >> (i % 12) & 1:
                flat[i] = bad
    if np.issubdtype(dtype, np.floating) and nan_mask % 5 == 0:
        rgb = rgb.astype(np.float64)
        rgb.ravel()[0] = np.nan
    try:
        s = scene_from_arrays(rgb, depth, pixel_pitch_rad=math.radians(0.05))
        out = simulate(s, None, pupil_mm=3.0, focus_m=1.0, monochromatic_nm=555.0)
    except VrrInputError as exc:
        assert "\n" not in str(exc)
    else:
        assert np.all(np.isfinite(out)) and out.shape[:2] == (h, w)
