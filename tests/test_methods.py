"""The survey's image-based methods and the thin-lens camera: exact limits and faithful defects."""

import math

import numpy as np
import pytest
from scipy.signal import fftconvolve

from vrr.errors import VrrInputError
from vrr.methods import METHODS, method_options, potmesil, render, rokita, shinya, slices
from vrr.methods.reference import render_reference, thin_lens
from vrr.methods.rokita import disc_distance, passes_for, rokita_kernel
from vrr.methods.slices import simulate
from vrr.optics.camera import IDFS, ThinLens, disc_kernel, gaussian_kernel
from vrr.optics.eye import Eye
from vrr.optics.eye_optics import EyeOptics
from vrr.scenes import layers as L
from vrr.scenes.scene import scene_from_arrays

EYE = Eye.from_file("wavefronts/isetbio_eye2.csv")  # 6 mm, 550 nm, with higher orders

# A 4 mm lens focused at infinity, a plane 1 m away: ΔD = −1 D, a circle 4 mrad = 12 px across.
DISC_PX = 12
PITCH = 4.0e-3 / DISC_PX
TEXTURE = L.texture("camera", shape=(64, 64), channels=1)
ONE_PLANE = L.layered_scene([L.plane(TEXTURE, depth_m=1.0)], pixel_pitch_rad=PITCH)
LENS = ThinLens(4.0, math.inf)


def convolve_edge(image2d, kernel):
    r = kernel.shape[0] // 2
    return fftconvolve(np.pad(np.asarray(image2d, float), r, mode="edge"),
                       np.asarray(kernel, float), mode="valid")


def centre_pad(k, n):
    p = (n - k.shape[0]) // 2
    return np.pad(k, p)


# ---- optics --------------------------------------------------------------------------------


def test_thin_lens_defocus_and_circle_of_confusion_follow_eq_5():
    lens = ThinLens(6.0, 0.5)
    z = np.array([[0.25, 0.5], [2.0, np.inf]])[None]  # n-dimensional, +inf allowed
    d = lens.defocus_map(z)
    assert d.shape == (1, 2, 2) and d.dtype == np.float64
    np.testing.assert_allclose(d[0], [[-2.0, 0.0], [1.5, 2.0]], rtol=0, atol=1e-12)
    np.testing.assert_allclose(lens.blur_diameter_rad(d), 6e-3 * np.abs(d), rtol=0, atol=1e-15)
    assert np.isnan(lens.blur_diameter_rad([np.nan]))[0]  # NaN in, NaN out
    assert lens.blur_diameter_rad(np.inf) == np.inf
    with pytest.raises(VrrInputError, match="depth_m"):
        lens.defocus_map([1.0, np.nan])
    with pytest.raises(VrrInputError, match="depth_m"):
        lens.defocus_map(0.0)
    # An eye uses the same sign (positive beyond the focus) and the pupil as its aperture.
    eye = EyeOptics(pupil_mm=3.0, accommodation_d=2.0)
    np.testing.assert_allclose(eye.defocus_map(z), d, rtol=0, atol=1e-12)
    np.testing.assert_allclose(eye.blur_diameter_rad(d), 3e-3 * np.abs(d), rtol=0, atol=1e-15)


@pytest.mark.parametrize("idf", list(IDFS))
def test_kernels_are_odd_centred_normalised_and_sized_by_the_circle(idf):
    lens = ThinLens(4.0, math.inf, idf=idf)
    k = lens.kernel(-1.0, pixel_pitch_rad=PITCH)
    assert k.dtype == np.float32 and k.ndim == 2 and k.shape[0] == k.shape[1]
    assert k.shape[0] % 2 == 1 and k.min() >= 0
    np.testing.assert_allclose(k, k[::-1, ::-1], rtol=0, atol=1e-6)  # centred, symmetric
    x = np.arange(k.shape[0]) - k.shape[0] // 2
    var = float((k.sum(axis=0) * x**2).sum())
    # A disc of radius R has R²/4 per axis; its Gaussian σ = d/4 the same; pixels add 1/12.
    assert var == pytest.approx((DISC_PX / 4) ** 2 + 1 / 12, rel=0.02 if idf != "airy" else 0.06)
    focused = lens.kernel(0.0, pixel_pitch_rad=PITCH)
    if idf == "airy":  # in focus: the Airy pattern, 2.44 λ/D = 0.34 mrad ≈ 1 px across
        assert 0.5 < focused.max() == focused[focused.shape[0] // 2, focused.shape[0] // 2] < 0.9
    else:
        np.testing.assert_array_equal(focused, [[1.0]])  # no blur at all


def test_disc_kernel_is_the_exact_area_over_each_pixel():
    # A disc of radius 3 covers the 5 × 5 pixels around its centre fully except the corners.
    k = disc_kernel(6.0) * math.pi * 9.0  # areas, px²
    assert k.shape == (9, 9)
    np.testing.assert_allclose(k[2:7, 3:6], 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(k.sum(), math.pi * 9.0, rtol=1e-12)
    # Against a 256²-per-pixel raster of the disc.
    t = (np.arange(-4.5 * 256, 4.5 * 256) + 0.5) / 256
    inside = (t[None, :] ** 2 + t[:, None] ** 2 <= 9.0).astype(float)
    raster = inside.reshape(9, 256, 9, 256).sum(axis=(1, 3)) / 256**2
    np.testing.assert_allclose(k, raster, rtol=0, atol=2e-3)
    np.testing.assert_array_equal(disc_kernel(0.0), [[1.0]])
    np.testing.assert_array_equal(gaussian_kernel(0.0), [[1.0]])
    for bad in (np.nan, np.inf, -1.0):
        with pytest.raises(VrrInputError, match="diameter_px"):
            disc_kernel(bad)
        with pytest.raises(VrrInputError, match="sigma_px"):
            gaussian_kernel(bad)


def test_bad_optics_and_methods_name_the_parameter_and_list_the_choices():
    with pytest.raises(VrrInputError, match="`aperture_mm`.*-1"):
        ThinLens(-1.0, 1.0)
    with pytest.raises(VrrInputError, match="`focus_m`"):
        ThinLens(4.0, 0.0)
    with pytest.raises(VrrInputError, match="'disc', 'gaussian', 'airy'; got 'box'"):
        ThinLens(4.0, 1.0, idf="box")
    with pytest.raises(VrrInputError, match="`defocus_d`"):
        LENS.kernel(np.nan, pixel_pitch_rad=PITCH)
    with pytest.raises(VrrInputError, match="`pixel_pitch_rad`"):
        LENS.kernel(1.0, pixel_pitch_rad=0.0)
    with pytest.raises(VrrInputError, match="`pupil_mm` must not exceed"):
        EyeOptics(EYE, pupil_mm=7.0, accommodation_d=0.0)
    assert list(METHODS) == ["slices", "potmesil", "rokita", "shinya", "reference"]
    with pytest.raises(VrrInputError, match="'slices', 'potmesil', 'rokita', 'shinya', "
                                            "'reference'; got 'gather'"):
        render(ONE_PLANE, LENS, method="gather")
    assert method_options("shinya") == ("n_slots", "seed", "explain", "progress")
    with pytest.raises(VrrInputError, match="takes no option 'step_d'; its options are 'n_slots'"):
        render(ONE_PLANE, LENS, method="shinya", step_d=0.1)
    with pytest.raises(VrrInputError, match="`optics`"):
        potmesil(ONE_PLANE, "thin lens")
    with pytest.raises(VrrInputError, match="`n_slots`"):
        shinya(ONE_PLANE, LENS, n_slots=0)
    with pytest.raises(VrrInputError, match="`step_d`"):
        rokita(ONE_PLANE, LENS, step_d=-0.1)
    with pytest.raises(VrrInputError, match="gaussian"):
        render(ONE_PLANE, ThinLens(4.0, 1.0, idf="gaussian"), method="reference")


# ---- each method on a plane at one depth ----------------------------------------------------


@pytest.mark.parametrize("idf", list(IDFS))
@pytest.mark.parametrize("method", ["slices", "potmesil"])
def test_slices_and_potmesil_on_a_plane_are_the_convolution_with_the_idf(method, idf):
    # Every pixel has the same circle: Potmesil's normalised scatter is then exactly the
    # convolution (weights sum to 1 everywhere), and so is a single slice.
    lens = ThinLens(4.0, math.inf, idf=idf)
    img = METHODS[method](ONE_PLANE, lens, crop_energy=1.0)
    assert img.dtype == np.float32 and img.shape == (64, 64, 1)
    exact = convolve_edge(TEXTURE[..., 0], lens.kernel(-1.0, pixel_pitch_rad=PITCH))
    np.testing.assert_allclose(img[..., 0], exact, rtol=0, atol=2e-6)


def test_potmesil_with_a_measured_eye_spreads_each_channel_by_its_own_psf():
    rgb = L.texture("astronaut", shape=(40, 48))
    scene = L.layered_scene([L.plane(rgb, depth_m=0.5)], pixel_pitch_rad=2 * math.pi / 10800)
    optics = EyeOptics(EYE, pupil_mm=4.0, accommodation_d=1.5)  # ΔD = −0.5 D, on a 1/8 D bin
    img = potmesil(scene, optics, crop_energy=1.0)
    for c in range(3):
        k = optics.kernel(-0.5, pixel_pitch_rad=scene.pixel_pitch_rad, channel=c)
        np.testing.assert_allclose(img[..., c], convolve_edge(rgb[..., c], k), rtol=0,
                                   atol=2e-5)
    # and the slicing engine with this optics is simulate itself
    flat = scene.flatten()
    np.testing.assert_array_equal(
        slices(flat, optics), simulate(flat, EYE, pupil_mm=4.0, accommodation_d=1.5))


def test_rokita_on_a_plane_is_its_n_pass_kernel_at_its_documented_distance_from_the_disc():
    img = rokita(ONE_PLANE, LENS)[..., 0].astype(np.float64)
    n, a = passes_for(DISC_PX)
    assert (n, a) == (18, 0.0)  # 12²/16 = 9 px² = 18 passes of ½ px²
    k = rokita_kernel(DISC_PX)
    x = np.arange(k.shape[0]) - k.shape[0] // 2
    assert float((k.sum(axis=0) * x**2).sum()) == pytest.approx(DISC_PX**2 / 16, rel=1e-9)
    np.testing.assert_allclose(img, convolve_edge(TEXTURE[..., 0], k), rtol=0, atol=2e-6)
    # Young's inequality: |K_n ⊛ f − K_disc ⊛ f| ≤ ½·range(f)·Σ|K_n − K_disc| (kernel sums equal).
    disc = convolve_edge(TEXTURE[..., 0], LENS.kernel(-1.0, pixel_pitch_rad=PITCH))
    bound = 0.5 * float(np.ptp(TEXTURE)) * disc_distance(DISC_PX)
    diff = np.abs(img - disc)
    assert diff.max() <= bound
    assert np.sqrt(np.mean(diff**2)) < 0.01  # measured 0.0089: far below the worst case
    # A fractional last pass makes up the variance between whole passes.
    n, a = passes_for(5.0)
    assert n * 0.5 + 2 * a == pytest.approx(25 / 16) and 0 < a < 0.25


def test_rokita_kernels_tend_to_the_continuum_distance_between_a_gaussian_and_the_disc():
    # The continuum limit, independently of vrr: a uniform disc of radius R (density 1/πR²)
    # against the Gaussian of its second moment (σ = R/2: density 2·exp(−2ρ²)/πR², ρ = r/R).
    # The Gaussian is above the disc for ρ < ρ₀ = √(ln 2 / 2) and beyond the rim, so
    # L1 = 2·[(1 − e^(−2ρ₀²) − ρ₀²) + e^(−2)] = 1 − ln 2 + 2/e².
    limit = 1.0 - math.log(2.0) + 2.0 * math.exp(-2.0)
    rho = (np.arange(2_000_000) + 0.5) * (4.0 / 2_000_000)  # midpoint rule over 0 ≤ ρ < 4
    gap = np.abs(2.0 * np.exp(-2.0 * rho**2) - (rho < 1.0))
    assert float(np.sum(gap * 2.0 * rho) * (4.0 / 2_000_000)) == pytest.approx(limit, abs=1e-6)
    assert limit == pytest.approx(0.578, abs=5e-4)  # the module notes' figure
    # The n-pass kernel is the product of two binomial distributions, B(2n, ½) per axis (a
    # circle of 16 px: n = 16²/8 = 32 passes, no fractional pass).
    from scipy.stats import binom

    n, a = passes_for(16.0)
    assert (n, a) == (32, 0.0)
    line = binom.pmf(np.arange(2 * n + 1), 2 * n, 0.5)
    np.testing.assert_allclose(rokita_kernel(16.0), np.pad(np.outer(line, line), 1), rtol=0,
                               atol=1e-15)
    # Its distance to a disc rasterised here (64² points per pixel, nearest pixel: the raster
    # misplaces area only along the rim, measured 3e-5 of L1).
    sub, half = 64, n + 1
    t = (np.arange(-(half + 0.5) * sub, (half + 0.5) * sub) + 0.5) / sub
    inside = (t[None, :] ** 2 + t[:, None] ** 2 <= 8.0**2).astype(float)
    raster = inside.reshape(2 * half + 1, sub, 2 * half + 1, sub).sum(axis=(1, 3))
    raster /= raster.sum()
    by_hand = float(np.abs(np.pad(np.outer(line, line), 1) - raster).sum())
    assert disc_distance(16.0) == pytest.approx(by_hand, abs=2e-4)
    # On the pixel grid the distance approaches the limit from below, the gap halving with
    # each doubling of the circle (a 1/d effect of the pixels): Richardson's extrapolation of
    # 16 and 32 px lands on the continuum value (measured 0.5773 against 0.5775).
    dist = {d: disc_distance(float(d)) for d in (8, 16, 32)}
    assert dist[8] < dist[16] < dist[32] < limit
    assert 0.4 < (limit - dist[32]) / (limit - dist[16]) < 0.6
    assert 2 * dist[32] - dist[16] == pytest.approx(limit, abs=2e-3)


def test_shinya_on_a_plane_is_the_accumulation_over_its_slots():
    # Every slot is a shift of the image: the result is the reference renderer's accumulation
    # with the same M lens points, and the M-point sampled circle approaches the disc with the
    # reference's slot-sampling error.
    m = 48
    img = shinya(ONE_PLANE, LENS, n_slots=m)
    assert img.dtype == np.float32 and img.shape == (64, 64, 1)
    np.testing.assert_allclose(img, thin_lens(ONE_PLANE, aperture_mm=4.0, focus_m=math.inf,
                                              n_pupil=m), rtol=0, atol=1e-6)
    k = LENS.kernel(-1.0, pixel_pitch_rad=PITCH)
    exact = convolve_edge(TEXTURE[..., 0], k)
    local_var = convolve_edge(TEXTURE[..., 0].astype(np.float64) ** 2, k) - exact**2
    sigma = float(np.sqrt(np.mean(np.maximum(local_var, 0.0))))
    err = img[..., 0] - exact
    assert np.sqrt(np.mean(err**2)) < 0.4 * sigma / math.sqrt(m)  # measured 0.27
    assert np.abs(err).max() < 2.5 * sigma / math.sqrt(m)  # measured 1.5


def test_shinya_with_a_measured_eye_traces_the_reference_renderers_rays():
    # Same lens points, the eye's wavefront slopes (coma, trefoil: an asymmetric blur), each
    # channel's wavelength and chromatic defocus: on a plane the buffer is the accumulation.
    rgb = L.texture("astronaut", shape=(40, 48))
    scene = L.layered_scene([L.plane(rgb, depth_m=1.0)], pixel_pitch_rad=2 * math.pi / 10800)
    optics = EyeOptics(EYE, pupil_mm=5.0, accommodation_d=0.0)
    img = shinya(scene, optics, n_slots=32)
    ref = render_reference(scene, EYE, pupil_mm=5.0, accommodation_d=0.0, n_pupil=32)
    np.testing.assert_allclose(img, ref, rtol=0, atol=1e-6)
    mirrored = render_reference(scene, EYE.mirrored(), pupil_mm=5.0, accommodation_d=0.0,
                                n_pupil=32)
    assert np.abs(mirrored - img).max() > 0.05  # the orientation of the eye's blur shows


MYOPE = Eye.from_file("wavefronts/case_myope_-3D.csv")  # best focus −2.86 D at 4 mm, 550 nm


def _point_on_a_plane(depth_m, n=96, pitch=0.6e-3):
    rgb = np.zeros((n, n, 1), np.float32)
    rgb[n // 2, n // 2] = 1.0
    return scene_from_arrays(rgb, np.full((n, n), depth_m), pixel_pitch_rad=pitch)


def _rms_radius_px(img):
    """√(E[r²]) of an image's energy about its centroid, pixels."""
    i = img[..., 0].astype(np.float64)
    i = i / i.sum()
    y, x = np.indices(i.shape)
    cy, cx = (i * y).sum(), (i * x).sum()
    return float(np.sqrt((i * ((y - cy) ** 2 + (x - cx) ** 2)).sum()))


def test_every_method_blurs_a_myope_by_its_own_refraction_as_the_slices_do():
    # The −3 D myope at 4 mm fixating 3 m: A = clamp(−2.86 + 0.33, 0, …) = 0, so a plane at 3 m
    # has ΔD = A − 1/z = −0.33 D, and its effective defocus, ΔD less the eye's best focus, is
    # +2.53 D of myopic blur: a disc 4 mm × 2.53 D = 10.1 mrad = 16.8 px across, RMS radius
    # d/(2√2) = 5.95 px. The slices' PSF (the full coefficients) has it; so must the per-pixel
    # methods. Before the eye's refraction entered blur_diameter_rad, Rokita's circle was
    # 4 mm × 0.33 D (RMS radius 0.80 px: nearly sharp).
    optics = EyeOptics(MYOPE, pupil_mm=4.0, focus_m=3.0, monochromatic_nm=550.0)
    best_focus = optics.state.best_focus_d
    assert optics.accommodation_d == 0.0 and best_focus == pytest.approx(-2.86, abs=0.01)
    pitch = 0.6e-3
    radius = {name: _rms_radius_px(METHODS[name](_point_on_a_plane(3.0), optics))
              for name in ("slices", "potmesil", "rokita", "shinya")}
    disc_px = 4e-3 * (-1 / 3 - best_focus) / pitch
    assert radius["rokita"] == pytest.approx(disc_px / (2 * math.sqrt(2)), rel=0.01)
    # Measured: slices 5.79, potmesil 5.79 (the same kernels), rokita 5.95, shinya 5.83 px. The
    # eye's PSF is not the defocus disc: its higher-order aberrations and diffraction widen it,
    # the 0.999 energy crop of its kernels narrows it (net −2.7 % here); Shinya samples the pupil
    # with 48 rays. 10 % holds all that and refuses the old, 7× too small, circle.
    for name in ("potmesil", "rokita", "shinya"):
        assert radius[name] == pytest.approx(radius["slices"], rel=0.10), (name, radius)
    # At the eye's far point (1/2.86 D = 0.35 m) the effective defocus is 0: every method is
    # sharp (slices: the higher-order aberrations' 0.79 px; Rokita with pupil·|ΔD| had 6.7 px).
    far = _point_on_a_plane(-1.0 / best_focus)
    for name in ("slices", "rokita"):
        assert _rms_radius_px(METHODS[name](far, optics)) < 1.0, name
    # The same eye with its accommodation given has the same blur (its best focus searched).
    given = EyeOptics(MYOPE, pupil_mm=4.0, accommodation_d=0.0, monochromatic_nm=550.0)
    assert given.state.best_focus_d is None
    np.testing.assert_allclose(given.blur_diameter_rad([-1 / 3, 0.0]),
                               optics.blur_diameter_rad([-1 / 3, 0.0]), rtol=1e-12)
    assert given.best_focus_d == best_focus


def test_an_aberration_free_eye_blurs_as_the_thin_lens_of_its_pupil():
    # No refraction of its own: the circle stays pupil·|ΔD|, and Rokita through the eye is
    # Rokita through the thin lens focused where the eye accommodates (1/3 m⁻¹ = A), in the same
    # bins (a thin lens's default bins follow its circle's growth; an eye's are 1/8 D).
    eye = EyeOptics(pupil_mm=4.0, focus_m=3.0)
    d = np.array([-2.0, -1 / 3, 0.0, 1.5])
    np.testing.assert_allclose(eye.blur_diameter_rad(d), 4e-3 * np.abs(d), rtol=0, atol=1e-15)
    scene = L.layered_scene([L.plane(TEXTURE, depth_m=0.5)], pixel_pitch_rad=PITCH).flatten()
    np.testing.assert_array_equal(rokita(scene, eye, step_d=0.125),
                                  rokita(scene, ThinLens(4.0, 3.0), step_d=0.125))


@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_explains_itself_and_reports_progress(method):
    lines, steps = [], []
    METHODS[method](ONE_PLANE, LENS, explain=lines.append,
                    progress=lambda done, total: steps.append((done, total)))
    assert any("thin lens, aperture 4 mm" in line for line in lines)
    assert steps and steps[-1][0] == steps[-1][1]


# ---- occlusion: the survey's Figure 4 ---------------------------------------------------------


def _bar_over_white(h=24, w=64, columns=(16, 48)):
    """A black bar at 0.5 m, in focus, over a white wall at 4 m (1.75 D behind the focus)."""
    bar = L.bar((h, w), depth_m=0.5, columns=columns, colour=(0.0, 0.0, 0.0))
    wall = L.plane(np.ones((h, w, 3), np.float32), depth_m=4.0)
    return L.layered_scene([bar, wall], pixel_pitch_rad=PITCH)


@pytest.mark.parametrize("method", ["shinya", "slices", "reference"])
def test_in_focus_occluder_stays_opaque(method):
    scene = _bar_over_white()
    lens = ThinLens(4.0, 0.5)  # the wall's circle: 4 mm × 1.75 D = 7 mrad = 21 px
    img = METHODS[method](scene, lens)
    np.testing.assert_allclose(img[:, 16:48], 0.0, rtol=0, atol=1e-6)  # opaque to the edge
    outside = np.r_[0:16, 48:64]
    np.testing.assert_allclose(img[:, outside], 1.0, rtol=0, atol=1e-5)  # no halo either way


def test_potmesil_turns_an_in_focus_occluder_translucent_brightest_at_its_border():
    # Faithful to the method: at a bar pixel the blurred wall's weight B(p) mixes with the bar's
    # own (a 1×1 kernel in focus), so the bar shows B/(1 + B) of white — the bright border of
    # the survey's Figure 4 — while the wall beside the bar stays white (normalised).
    scene = _bar_over_white()
    lens = ThinLens(4.0, 0.5)
    img = potmesil(scene, lens, crop_energy=1.0)[..., 0].astype(np.float64)
    wall = np.ones((24, 64))
    wall[:, 16:48] = 0.0
    b = convolve_edge(wall, lens.kernel(1.75, pixel_pitch_rad=PITCH))
    expected = np.where(wall > 0, 1.0, b / (1.0 + b))
    np.testing.assert_allclose(img, expected, rtol=0, atol=2e-6)
    row = img[12]
    assert row[16] > 0.3 and row[47] > 0.3  # the bar's border glows (B ≈ ½: a third of white)
    assert row[32] < 1e-6  # its middle, beyond the wall's blur radius (10.5 px), stays black
    assert np.all(np.diff(row[16:33]) <= 1e-7)  # darkening monotonically towards the middle
    # Shinya's buffer and the slicing engine keep the same bar black (previous test).


# ---- energy ---------------------------------------------------------------------------------


def _white_world():
    h, w = 40, 48
    white = np.ones((h, w, 3), np.float32)
    corner = np.zeros((h, w), bool)
    corner[:2, :2] = True  # a dark corner, so that clipping to the input range cannot hide a loss
    rng = np.random.default_rng(3)
    layers = [L.bar((h, w), depth_m=0.4, rows=(22, 30)),
              L.occluder((h, w), depth_m=0.5, mask=corner, colour=(0.0, 0.0, 0.0)),
              L.tilted_plane(white, depth_first_m=0.6, depth_last_m=1.5,
                             alpha=rng.uniform(0, 1, (h, w)).astype(np.float32)),
              L.occluder((h, w), depth_m=1.6, mask=rng.uniform(0, 1, (h, w)) > 0.5),
              L.plane(white, depth_m=math.inf)]
    return L.layered_scene(layers, pixel_pitch_rad=PITCH)


OPTICS = {
    "disc": lambda: ThinLens(4.0, 1.0),
    "gaussian": lambda: ThinLens(4.0, 1.0, idf="gaussian"),
    "airy": lambda: ThinLens(4.0, 1.0, idf="airy"),
    "eye": lambda: EyeOptics(EYE, pupil_mm=4.0, focus_m=1.0, monochromatic_nm=550.0),
}


@pytest.mark.parametrize("optics", list(OPTICS))
def test_every_method_keeps_a_white_world_white(optics):
    scene = _white_world()
    o = OPTICS[optics]()
    # Far from the dark corner (at −1 D: a circle 12 px across; 6σ of Rokita's) all is white.
    far = np.ones((40, 48), bool)
    far[:20, :20] = False
    for name, method in METHODS.items():
        if name == "reference" and optics == "gaussian":
            continue  # no ray model (refused: test above)
        img = method(scene, o)
        assert img.dtype == np.float32 and img.shape == (40, 48, 3), name
        np.testing.assert_allclose(img[far], 1.0, rtol=0, atol=2e-5, err_msg=name)
        assert img[0, 0].max() < 0.999, name  # the corner is darker: the clip is not [1, 1]


# ---- thin lens through the slicing engine = the eye path, geometric limit ----------------------


def test_thin_lens_slices_equal_an_aberration_free_eye_of_the_same_aperture():
    # The eye path: an aberration-free eye, 4 mm pupil, accommodated at 2 D (focused at 0.5 m),
    # no chromatic aberration, 550 nm: its kernels are the diffraction PSFs of defocus.
    pitch = 2 * math.pi / 10800  # 2′ pixels: λ/D = 0.47′, a quarter pixel
    eye_kw = dict(pupil_mm=4.0, accommodation_d=2.0, lca=False, monochromatic_nm=550.0,
                  crop_energy=1.0)
    optics_eye = EyeOptics(pupil_mm=4.0, accommodation_d=2.0, lca=False, monochromatic_nm=550.0)
    rms = {}
    for dd in (1.0, 2.0, 4.0):  # the plane lies dd diopters nearer than the focus
        scene = L.layered_scene([L.plane(TEXTURE, depth_m=1 / (2 + dd))],
                                pixel_pitch_rad=pitch).flatten()
        eye = simulate(scene, Eye.aberration_free(), **eye_kw)
        # Same physics exactly: the thin lens's diffraction-limited IDF is the eye's PSF.
        airy = slices(scene, ThinLens(4.0, 0.5, idf="airy"), crop_energy=1.0)
        np.testing.assert_allclose(airy, eye, rtol=0, atol=1e-5)
        # The geometric limit: the uniform disc. The defocused PSF differs from it by its
        # Fresnel ripples and a rim blurred over ~λ/D; Young's inequality bounds the image
        # difference by ½·range·Σ|K_disc − K_eye| (measured L1: 0.23, 0.18, 0.16).
        disc = slices(scene, ThinLens(4.0, 0.5), crop_energy=1.0)
        kd = ThinLens(4.0, 0.5).kernel(-dd, pixel_pitch_rad=pitch)
        ke = optics_eye.kernel(-dd, pixel_pitch_rad=pitch)
        n = max(kd.shape[0], ke.shape[0])
        l1 = float(np.abs(centre_pad(kd, n) - centre_pad(ke, n)).sum(dtype=np.float64))
        diff = np.abs(disc - eye)
        assert diff.max() <= 0.5 * float(np.ptp(TEXTURE)) * l1 + 1e-5
        rms[dd] = float(np.sqrt(np.mean(diff**2)))
    # On a natural texture the RMS is a fraction of a percent of the range (measured 0.0020,
    # 0.0012, 0.0009), falling as the geometric blur outgrows the diffraction.
    assert max(rms.values()) < 0.003
    assert rms[4.0] < rms[1.0]
    # Two depths, both far from focus (−2 D bar over a +1.5 D wall): the same engine, the same
    # occlusion, kernels that differ only by diffraction.
    bar = L.bar((64, 64), depth_m=0.25, columns=(24, 40), colour=(0.1,))
    scene = L.layered_scene([bar, L.plane(TEXTURE, depth_m=2.0)], pixel_pitch_rad=pitch)
    flat = scene.flatten()
    eye = simulate(flat, Eye.aberration_free(), **eye_kw)
    disc = slices(flat, ThinLens(4.0, 0.5), crop_energy=1.0)
    assert float(np.sqrt(np.mean((disc - eye) ** 2))) < 0.004
