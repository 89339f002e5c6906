"""PSF windows against an unaliased reference: the period holds what falls outside the window.

The reference is a direct matrix DFT of a finely sampled pupil (numpy only): the transform is
evaluated at each output angle, so nothing outside the window can wrap onto it; the pupil's own
sampling period (M samples across → M·λ/D) lies far beyond every window here.
"""

import math

import numpy as np
import pytest

from vrr.optics.eye import Eye
from vrr.optics.psf import (
    ARCMIN,
    AliasingWarning,
    TruncationWarning,
    psf_from_coefficients,
    required_size,
    sampling_plan,
)
from vrr.wavefront.zernike import wavefront

pytestmark = pytest.mark.filterwarnings("ignore::vrr.optics.psf.TruncationWarning")

EYE3 = "wavefronts/isetbio_eye3.csv"  # ISETBio's measured eye 3 (wavefronts/README.md)


def reference_psf(c, *, pupil_mm, wavelength_nm, pixel_arcmin, size, defocus_d=0.0,
                  samples=768, sub_pixels=1):
    """|∫ P(x) e^{-2πi x·θ/λ} dx|² at each pixel (mean over sub_pixels² points), ISETBio view,
    sum 1: row 0 = +y in the pupil, a +x tilt moving the PSF to smaller column index."""
    h = samples // 2 + 2
    k = np.arange(-h, h + 1)
    dx = pupil_mm / samples
    s = (np.arange(7) - 3) / 7.0
    X = k[None, :, None, None] + s[None, None, None, :]
    Y = k[:, None, None, None] + s[None, None, :, None]
    amp = (X**2 + Y**2 <= (samples / 2) ** 2).mean(axis=(2, 3))  # grey edge, 7 × 7 per cell
    x = k * dx
    xx, yy = np.meshgrid(x, -x)  # row 0 = +y
    inside = amp > 0
    r = pupil_mm / 2
    W = np.zeros_like(xx)
    W[inside] = wavefront(c, xx[inside] / r, yy[inside] / r) if np.any(c) else 0.0
    W += defocus_d * (xx**2 + yy**2) / 2  # µm: D × mm² / 2
    field = amp * np.exp(-2j * np.pi * W / (wavelength_nm * 1e-3))
    off = (np.arange(sub_pixels) - (sub_pixels - 1) / 2) / sub_pixels
    n = np.arange(size) - size // 2
    theta = (n[:, None] + off[None, :]).ravel() * pixel_arcmin * ARCMIN
    lam_mm = wavelength_nm * 1e-6
    Ex = np.exp(-2j * np.pi * np.outer(theta, x) / lam_mm)
    Ey = np.exp(+2j * np.pi * np.outer(theta, -x) / lam_mm)  # rows of field run +y → −y
    U = Ey @ field @ Ex.T
    intensity = (U.real**2 + U.imag**2).reshape(size, sub_pixels, size, sub_pixels)
    out = intensity.mean(axis=(1, 3))
    return out / out.sum()


def peak_error(ours, ref):
    return float(np.abs(ours - ref).max() / ref.max())


FREE = np.zeros(6)


def _cases():
    c3 = Eye.from_file(EYE3).coefficients_for(3.0, wavelength_nm=450.0)
    c2 = Eye.from_file(EYE3).coefficients_for(2.0, wavelength_nm=555.0)
    # (name, coefficients, pupil mm, wavelength nm, pixel arcmin, size or None = minimum, D)
    return [
        ("measured eye, 129 px at 0.25′, 450 nm, 3 mm", c3, 3.0, 450.0, 0.25, 129, 0.0),
        ("1 mm pupil at +20 D, smallest window", FREE, 1.0, 555.0, 1.0, None, 20.0),
        ("1 mm pupil at −20 D, smallest window", FREE, 1.0, 555.0, 1.0, None, -20.0),
        ("4 mm pupil at 3 D, 1′", FREE, 4.0, 555.0, 1.0, None, 3.0),
        ("measured eye, 2 mm at −8 D", c2, 2.0, 555.0, 1.0, None, -8.0),
    ]


@pytest.mark.parametrize("integrate", [True, False], ids=["pixel-integrated", "point-sampled"])
@pytest.mark.parametrize("case", range(5))
def test_every_window_is_within_one_percent_of_peak_of_the_true_psf(case, integrate):
    name, c, pupil, wl, pixel, size, d = _cases()[case]
    if size is None:
        size = required_size(c, pupil_mm=pupil, wavelength_nm=wl, pixel_arcmin=pixel,
                             defocus_d=d)
    ours = psf_from_coefficients(c, pupil_mm=pupil, wavelength_nm=wl, pixel_arcmin=pixel,
                                 size=size, defocus_d=d, integrate=integrate)
    ref = reference_psf(c, pupil_mm=pupil, wavelength_nm=wl, pixel_arcmin=pixel, size=size,
                        defocus_d=d, sub_pixels=9 if integrate else 1)
    assert peak_error(ours, ref) < 0.01, name


def test_the_nyquist_period_alone_aliases_and_the_bound_is_what_fixes_it():
    # the 1 mm / 20 D case: ~10 % low at the centre on the Nyquist period
    size = required_size(FREE, pupil_mm=1.0, wavelength_nm=555.0, pixel_arcmin=1.0,
                         defocus_d=20.0)
    kw = dict(pupil_mm=1.0, wavelength_nm=555.0, pixel_arcmin=1.0, size=size, defocus_d=20.0)
    ref = reference_psf(FREE, **kw)
    kernel = psf_from_coefficients(FREE, **kw, integrate=False, aliasing="kernel")
    assert peak_error(kernel, ref) > 0.05
    plan = sampling_plan(FREE, **kw, integrate=False, aliasing="kernel")
    bounded = sampling_plan(FREE, **kw, integrate=False)
    # the bound: rim phase step 2π·g/(L·pixel) ≤ 0.4 rad, g = 20 D × 0.5 mm = 10 mrad
    assert bounded.period_px >= 2 * math.pi * 10e-3 / (0.4 * ARCMIN)
    assert plan.period_px < bounded.period_px


@pytest.mark.parametrize("case", [3, 4])
def test_rendering_kernels_keep_the_nyquist_period_within_one_percent_in_l1(case):
    # what a convolution sees of a kernel's error is its L1 norm (both sum to 1)
    name, c, pupil, wl, pixel, _, d = _cases()[case]
    size = required_size(c, pupil_mm=pupil, wavelength_nm=wl, pixel_arcmin=pixel, defocus_d=d,
                         margin=20.0)
    ours = psf_from_coefficients(c, pupil_mm=pupil, wavelength_nm=wl, pixel_arcmin=pixel,
                                 size=size, defocus_d=d, aliasing="kernel")
    ref = reference_psf(c, pupil_mm=pupil, wavelength_nm=wl, pixel_arcmin=pixel, size=size,
                        defocus_d=d, sub_pixels=9)
    assert np.abs(ours - ref).sum() < 0.01, name


def test_a_budget_too_small_for_the_bound_warns_and_still_computes():
    kw = dict(pupil_mm=4.0, wavelength_nm=555.0, pixel_arcmin=1.0, size=61, defocus_d=3.0)
    base = sampling_plan(FREE, **kw, aliasing="kernel")
    budget = 48 * (2 * base.fine_px) ** 2  # room for twice the base fine grid, not the bound
    with pytest.warns(AliasingWarning, match="memory budget"):
        out = psf_from_coefficients(FREE, **kw, max_memory_bytes=budget)
    assert out.shape == (61, 61) and np.isclose(out.sum(), 1.0)
    with pytest.warns(TruncationWarning):  # and the other warnings still come through
        psf_from_coefficients(FREE, pupil_mm=2.0, wavelength_nm=550.0, pixel_arcmin=0.5, size=9,
                              aliasing="kernel")
