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
    kw = dict(pupil_mm=pupil, wavelength_nm=550.0, pixel_arcmin=1.0, size=41)
    psf = eye_psf(eye, **kw)
    perfect = eye_psf(Eye.aberration_free(wavelength_nm=550.0), **kw)
    assert np.all(np.isfinite(psf))
    assert eye.strehl(pupil) > 0.5  # a tiny pupil is nearly perfect
    # ... so its PSF is nearly the Airy pattern of that pupil, the closer the smaller
    assert np.abs(psf - perfect).max() < (0.02 if pupil < 1 else 0.5) * perfect.max()


@pytest.mark.parametrize("wavelength", [380.0, 450.0, 700.0, 780.0])
def test_wavelengths_380_to_780_nm(wavelength):
    eye = Eye.from_file("wavefronts/indiana_60_OD_r00.csv")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TruncationWarning)
        kw = dict(pupil_mm=3.0, wavelength_nm=wavelength, pixel_arcmin=1.0, size=61)
        psf = eye_psf(eye, **kw)
        perfect = eye_psf(Eye.aberration_free(wavelength_nm=wavelength), **kw)
    assert np.all(np.isfinite(psf)) and psf.min() >= 0
    assert psf.max() <= perfect.max() * (1 + 1e-9)  # no aberration beats diffraction


def test_order_10_and_keratoconus_obey_sampling_or_say_which_limit():
    for name in ("isetbio_eye5.csv", "case_keratoconus_like.csv"):
        eye = Eye.from_file(f"wavefronts/{name}")
        c = eye.coefficients_for(6.0)
        n = required_size(c, pupil_mm=6.0, wavelength_nm=550.0, pixel_arcmin=1.0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TruncationWarning)
            psf = eye_psf(eye, pupil_mm=6.0, wavelength_nm=550.0, pixel_arcmin=1.0, size=n)
            perfect = eye_psf(Eye.aberration_free(wavelength_nm=550.0), pupil_mm=6.0,
                              wavelength_nm=550.0, pixel_arcmin=1.0, size=n)
        assert np.all(np.isfinite(psf))
        # no aberration beats diffraction: the peak stays below the diffraction-limited one
        assert psf.max() <= perfect.max() * (1 + 1e-9)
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


def test_fft_blur_of_a_hard_checkerboard_equals_direct_convolution():
    # The output is clipped to the input's range, so "no ringing" is tested against the exact
    # answer instead: a black/white checkerboard split between two neighbouring slices (which
    # blend: R = Σ B_k(α_k·c) / Σ B_k(α_k)), each blurred by its own disc, computed here by
    # direct convolution with edge replication. FFT ringing or wrap-around would show as a
    # difference the clip cannot hide.
    from scipy.ndimage import convolve

    from vrr.engine.composite import render_slices
    from vrr.optics.camera import disc_kernel

    cb = (np.indices((32, 32)).sum(axis=0) // 4 % 2).astype(np.float32)
    near = np.arange(32)[None, :] < 16
    defocus = np.where(near, 0.125, 0.0) * np.ones((32, 1))
    kernels = {0.0: disc_kernel(5.0), 0.125: disc_kernel(9.0)}
    img = render_slices(cb[..., None], defocus, lambda d, c: kernels[round(d, 3)],
                        shared_kernel=True, crop_energy=1.0)
    num = den = 0.0
    for d, k in kernels.items():
        alpha = (defocus == d).astype(float) * np.ones((32, 32))
        num = num + convolve(alpha * cb, k, mode="nearest")
        den = den + convolve(alpha, k, mode="nearest")
    np.testing.assert_allclose(img[..., 0], num / den, rtol=0, atol=2e-5)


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


_NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64).map(repr),
    st.integers(-10**6, 10**6).map(str),
    st.sampled_from(["0", "-0.0", "1e308", "-1e308", "1e-320", "nan", "NaN", "inf", "-inf", "1e",
                     ".", "+", "0x10", "1_000", "١٢", "3,5", " 7 ", ""]))
_SEPARATORS = st.sampled_from([",", "\t", " ", ";", ", ", "  "])
_HEADERS = st.sampled_from([
    "# format: vrr-eye", "# version: 1", "# ordering: ansi", "# ordering: noll", "# units: um",
    "# units: nm", "# units: waves", "# pupil_mm: 6", "# pupil_mm: -1", "# pupil_mm: nan",
    "# wavelength_nm: 550", "# wavelength_nm: 5e9", "# eye: OD", "# eye: left", "# age_years: 60",
    "# pupil 5.0 mm", "j,c_um", "index,value", "# comment", "", "{", "[1, 2]"])


@st.composite
def _near_valid_file(draw):
    """Text a coefficient reader must parse or refuse in one line: headers, numbers of every
    kind (huge, tiny, NaN, malformed) in one or more columns, index,value rows, blank lines."""
    lines = draw(st.lists(_HEADERS, max_size=4))
    columns = draw(st.integers(1, 4))
    sep = draw(_SEPARATORS)
    indexed = draw(st.booleans())
    for i in range(draw(st.integers(0, 30))):
        row = [draw(_NUMBERS) for _ in range(columns)]
        lines.append(sep.join(([str(i)] if indexed else []) + row))
        if draw(st.integers(0, 9)) == 0:
            lines.append(draw(_HEADERS))
    return "\n".join(lines) + draw(st.sampled_from(["", "\n", "\r\n"]))


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(_near_valid_file())
def test_near_valid_coefficient_files_parse_or_fail_in_one_line(tmp_path, text):
    """Most of these reach the number and header parsers (random bytes rarely do)."""
    path = tmp_path / "eye.csv"
    path.write_text(text, encoding="utf-8")
    try:
        rec = read_coefficients(path, eye_index=0)
    except VrrInputError as exc:
        msg = str(exc)
        assert "\n" not in msg and str(path) in msg, msg
    else:
        c = np.asarray(rec.coefficients_um)
        assert c.size >= 1 and np.all(np.isfinite(c))
        assert rec.pupil_mm is None or (math.isfinite(rec.pupil_mm) and rec.pupil_mm > 0)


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
