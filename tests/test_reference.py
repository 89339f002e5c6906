"""The ground-truth reference renderer and layered scenes: physics it must get exactly right."""

import math

import numpy as np
import pytest
from scipy.signal import fftconvolve

from vrr.errors import VrrInputError
from vrr.methods.reference import (
    SingleLayerWarning,
    diffraction_blur_mrad,
    diffraction_defocus_d,
    render_reference,
    thin_lens,
)
from vrr.methods.slices import simulate
from vrr.optics.chromatic import lca_defocus_d
from vrr.optics.eye import Eye
from vrr.optics.focus import eye_state
from vrr.optics.pupil import pupil_samples
from vrr.optics.stiles_crawford import sce_rho
from vrr.scenes import layers as L
from vrr.scenes.layers import Layer, LayeredScene
from vrr.scenes.scene import scene_from_arrays

EYE = Eye.from_file("wavefronts/isetbio_eye2.csv")  # 6 mm, 550 nm, with higher orders


def disc_kernel(diameter_px, *, bilinear=False, sub=32):
    """The geometric PSF of pure defocus (a uniform disc), finely rasterised at integer offsets.

    ``sub``² points per pixel inside the disc are binned to their nearest pixel (the disc
    integrated over each pixel: PSF ⊛ box), or spread bilinearly (PSF ⊛ box ⊛ box).
    """
    r = diameter_px / 2.0
    half = int(math.ceil(r)) + 2
    t = (np.arange(-half * sub, half * sub) + 0.5) / sub
    X, Y = np.meshgrid(t, t)
    inside = X * X + Y * Y <= r * r
    xs, ys = X[inside], Y[inside]
    k = np.zeros((2 * half + 1, 2 * half + 1))
    if not bilinear:
        np.add.at(k, (np.floor(ys + 0.5).astype(int) + half,
                      np.floor(xs + 0.5).astype(int) + half), 1.0)
    else:
        x0, y0 = np.floor(xs).astype(int), np.floor(ys).astype(int)
        fx, fy = xs - x0, ys - y0
        for dy, wy in ((0, 1 - fy), (1, fy)):
            for dx, wx in ((0, 1 - fx), (1, fx)):
                np.add.at(k, (y0 + dy + half, x0 + dx + half), wy * wx)
    return k / k.sum()


def convolve_edge(image2d, kernel):
    r = kernel.shape[0] // 2
    return fftconvolve(np.pad(image2d, r, mode="edge"), kernel, mode="valid")


# A textured plane 1 m away, the eye accommodated at infinity (ΔD = −1 D), a 4 mm pupil: a disc
# 4 mrad across, 12 pixels at this pitch.
DISC_PX = 12
PITCH = 4.0e-3 / DISC_PX
TEXTURE = L.texture("camera", shape=(64, 64), channels=1)
ONE_PLANE = L.layered_scene([L.plane(TEXTURE, depth_m=1.0)], pixel_pitch_rad=PITCH)


def one_plane(n, interpolation="nearest"):
    img = render_reference(ONE_PLANE, pupil_mm=4.0, accommodation_d=0.0, n_pupil=n, lca=False,
                           interpolation=interpolation)
    assert img.dtype == np.float32 and img.shape == (64, 64, 1)
    return img[..., 0].astype(np.float64)


@pytest.mark.parametrize("interpolation", ["nearest", "bilinear"])
def test_one_layer_converges_to_convolution_with_the_geometric_disc(interpolation):
    kernel = disc_kernel(DISC_PX, bilinear=interpolation == "bilinear")
    exact = convolve_edge(TEXTURE[..., 0].astype(np.float64), kernel)
    n = 1024
    err = one_plane(n, interpolation) - exact
    # Tolerance from the sample count: n independent rays would leave each pixel an error of
    # σ_p/√n, σ_p the spread of the scene under its disc; the spiral must do no worse.
    local_var = convolve_edge(TEXTURE[..., 0].astype(np.float64) ** 2, kernel) - exact**2
    sigma = float(np.sqrt(np.mean(np.maximum(local_var, 0.0))))
    rms = float(np.sqrt(np.mean(err**2)))
    assert rms < 0.25 * sigma / math.sqrt(n)  # measured: 0.11 (nearest), 0.028 (bilinear)
    assert np.abs(err).max() < 2 * sigma / math.sqrt(n)  # measured: 0.64, 0.14


def test_error_falls_faster_than_one_over_root_n():
    exact = convolve_edge(TEXTURE[..., 0].astype(np.float64), disc_kernel(DISC_PX))
    ns = np.array([16, 64, 256, 1024])
    errs = np.array([np.sqrt(np.mean((one_plane(int(n)) - exact) ** 2)) for n in ns])
    rate = np.polyfit(np.log(ns), np.log(errs), 1)[0]
    assert np.all(np.diff(errs) < 0)
    assert rate < -0.6  # measured −0.78 (nearest pixel; bilinear −1.05): better than n^(−1/2)


def test_in_focus_occluder_stays_opaque_and_sharp_over_a_blurred_background():
    h, w = 48, 64
    background = L.plane(L.texture("astronaut", shape=(h, w)), depth_m=4.0, name="far")
    bar = L.bar((h, w), depth_m=0.5, columns=(28, 36), colour=(0.2, 0.9, 0.4), name="bar")
    kw = dict(pupil_mm=6.0, accommodation_d=2.0, n_pupil=128, lca=False)  # bar in focus
    both = render_reference(L.layered_scene([bar, background], pixel_pitch_rad=PITCH), **kw)
    alone = render_reference(L.layered_scene([background], pixel_pitch_rad=PITCH), **kw)
    np.testing.assert_array_equal(both[:, 28:36], np.broadcast_to(
        np.float32([0.2, 0.9, 0.4]), (h, 8, 3)))          # opaque, its edges sharp
    outside = np.ones(w, bool)
    outside[28:36] = False
    # Beside it the background is blurred in full — including what lies behind the bar — with
    # no halo of the bar's colour and no dark rim.
    np.testing.assert_allclose(both[:, outside], alone[:, outside], rtol=0, atol=1e-6)
    assert np.abs(alone[:, 26:38] - background.rgb[:, 26:38]).max() > 0.05  # it is blurred


def test_blurred_foreground_turns_semi_transparent_and_shows_the_layer_hidden_behind_it():
    # The wall is red, except behind the bar, where it is blue: the flattened RGB-D scene holds
    # no blue at all; the layered scene holds it in full. Wall in focus, bar defocused by −1.5 D.
    h, w = 16, 96
    wall_rgb = np.zeros((h, w, 3), np.float32)
    wall_rgb[..., 0] = 1.0
    wall_rgb[:, 44:52] = (0.0, 0.0, 1.0)
    wall = L.plane(wall_rgb, depth_m=2.0)
    bar = L.bar((h, w), depth_m=0.5, columns=(44, 52), colour=(0.0, 1.0, 0.0))
    scene = L.layered_scene([bar, wall], pixel_pitch_rad=PITCH)
    assert scene.flatten().rgb[..., 2].max() == 0.0
    img = render_reference(scene, pupil_mm=4.0, accommodation_d=0.5, n_pupil=1024, lca=False)
    # Expected from the geometry alone: a ray through pupil x (mm) sees the bar displaced by
    # ΔD·x·1e-3/pitch pixels; the wall behind shows where it misses the bar. Integrate over the
    # disc's chord lengths on a fine grid.
    shift_per_mm = (0.5 - 1 / 0.5) * 1e-3 / PITCH
    xs = np.linspace(-2.0, 2.0, 40001)
    chord = np.sqrt(np.maximum(4.0 - xs * xs, 0.0))
    cols = np.arange(w)
    hit = np.floor(cols[:, None] + shift_per_mm * xs[None, :] + 0.5)
    on_bar = (np.clip(hit, 0, w - 1) >= 44) & (np.clip(hit, 0, w - 1) < 52)
    bar_share = (on_bar * chord).sum(axis=1) / chord.sum()
    blue = np.where((cols >= 44) & (cols < 52), 1.0 - bar_share, 0.0)
    np.testing.assert_allclose(img[h // 2, :, 1], bar_share, atol=0.01)
    np.testing.assert_allclose(img[h // 2, :, 2], blue, atol=0.01)
    assert img[h // 2, 48, 2] > 0.3              # the hidden blue shows through the bar's middle
    edge = img[h // 2, 36:60, 1]
    assert np.any((edge > 0.1) & (edge < 0.9))   # a semi-transparent edge, not a hard one


@pytest.mark.parametrize("interpolation", ["nearest", "bilinear"])
def test_white_world_stays_white(interpolation):
    h, w = 40, 48
    white = np.ones((h, w, 3), np.float32)
    rng = np.random.default_rng(3)
    layers = [L.bar((h, w), depth_m=0.4, rows=(10, 18)),
              L.tilted_plane(white, depth_first_m=0.6, depth_last_m=1.5,
                             alpha=rng.uniform(0, 1, (h, w)).astype(np.float32)),
              L.occluder((h, w), depth_m=1.6, mask=rng.uniform(0, 1, (h, w)) > 0.5),
              L.plane(white, depth_m=math.inf)]
    scene = L.layered_scene(layers, pixel_pitch_rad=PITCH)
    img = render_reference(scene, EYE, pupil_mm=5.0, accommodation_d=1.0, n_pupil=48, lca=True,
                           sce=True, keep_tilt=True, interpolation=interpolation)
    assert img.dtype == np.float32 and img.shape == (h, w, 3)
    np.testing.assert_allclose(img, 1.0, rtol=0, atol=1e-5)  # frame edges included


def _three_layers(h=40, w=56):
    tex = L.texture("coffee", shape=(h, w))
    return L.layered_scene([
        L.bar((h, w), depth_m=0.3, columns=(w // 3, w // 2), colour=(0.9, 0.8, 0.1)),
        L.tilted_plane(L.texture("chelsea", shape=(h, w)), depth_first_m=0.45, depth_last_m=1.2,
                       alpha=(np.arange(h) < 25)[:, None] * np.ones(w, np.float32)),
        L.plane(tex, depth_m=3.0)], pixel_pitch_rad=PITCH)


def test_a_perfect_eye_is_a_thin_lens():
    scene = _three_layers()
    eye_img = render_reference(scene, Eye.aberration_free(), pupil_mm=5.0, focus_m=0.5,
                               n_pupil=64, lca=False)
    lens_img = thin_lens(scene, aperture_mm=5.0, focus_m=0.5, n_pupil=64)
    np.testing.assert_allclose(eye_img, lens_img, rtol=0, atol=1e-6)
    # A myope's defocus coefficient goes through the Zernike gradients: +1 D of myopic c₂⁰ at a
    # relaxed accommodation is a thin lens focused at 1 m (its far point).
    c4 = 1.0 * 3.0**2 / (4 * math.sqrt(3))  # µm over the 6 mm pupil
    myope = Eye([0, 0, 0, 0, c4], 6.0, 555.0)
    myope_img = render_reference(scene, myope, pupil_mm=5.0, accommodation_d=0.0, n_pupil=64,
                                 lca=False, interpolation="bilinear")
    lens_img = thin_lens(scene, aperture_mm=5.0, focus_m=1.0, n_pupil=64,
                         interpolation="bilinear")
    np.testing.assert_allclose(myope_img, lens_img, rtol=0, atol=1e-4)


@pytest.mark.parametrize("j, axis", [(2, 1), (1, 0)])
def test_tilt_moves_the_image_towards_column_0_and_row_0_in_the_patient_view(j, axis):
    # +x tilt (j = 2, Z = 2ρcosθ) has slope 2c/r mrad; chosen to shift by exactly 3 pixels.
    radius = 2.0
    c = np.zeros(3)
    c[j] = 3 * PITCH * 1e3 * radius / 2
    eye = Eye(c, 4.0, 555.0)
    rgb = np.zeros((21, 21, 1), np.float32)
    rgb[10, 10] = 1.0
    scene = L.layered_scene([L.plane(rgb, depth_m=math.inf)], pixel_pitch_rad=PITCH)
    kw = dict(pupil_mm=4.0, accommodation_d=0.0, n_pupil=16, lca=False)
    img = render_reference(scene, eye, keep_tilt=True, **kw)[..., 0]
    expected = np.zeros((21, 21))
    row, col = (10, 7) if axis == 1 else (7, 10)
    expected[row, col] = 1.0  # 3 px towards column 0 (+x tilt) or row 0 (+y tilt)
    np.testing.assert_allclose(img, expected, rtol=0, atol=1e-6)
    np.testing.assert_allclose(render_reference(scene, eye, **kw)[..., 0], rgb[..., 0],
                               rtol=0, atol=1e-6)  # tilt dropped by default
    # The slicing engine (diffraction PSFs, vrr psf --view patient) moves it the same way.
    flat = scene_from_arrays(rgb, np.full((21, 21), np.inf), pixel_pitch_rad=PITCH)
    sim = simulate(flat, eye, keep_tilt=True, monochromatic_nm=555.0, crop_energy=1.0,
                   **{k: v for k, v in kw.items() if k != "n_pupil"})[..., 0]
    grid = np.indices((21, 21))[axis]
    assert np.sum(sim * grid) / np.sum(sim) == pytest.approx(7.0, abs=0.05)


def test_agrees_with_the_slicing_engine_where_geometric_blur_dominates():
    # A measured eye (coma, trefoil, …) at a 6 mm pupil, 1 D of defocus and LCA: the geometric
    # blur is ~25× the Airy disc, so the diffraction PSFs of the slicing engine and the rays of
    # the reference must give the same image — orientation of the asymmetric PSF included.
    pitch = math.pi / (180 * 60)  # 1′ pixels
    rgb = L.texture("astronaut", shape=(64, 64))
    scene = L.layered_scene([L.plane(rgb, depth_m=1.0)], pixel_pitch_rad=pitch)
    kw = dict(pupil_mm=6.0, accommodation_d=0.0)
    sim = simulate(scene.flatten(), EYE, crop_energy=1.0, **kw)
    ref = render_reference(scene, EYE, n_pupil=1024, **kw)
    rms = float(np.sqrt(np.mean((ref - sim) ** 2)))
    assert rms < 0.006 and np.abs(ref - sim).max() < 0.035  # measured 0.0030, 0.017
    mirrored = render_reference(scene, EYE.mirrored(), n_pupil=1024, **kw)
    assert np.sqrt(np.mean((mirrored - sim) ** 2)) > 3 * rms  # measured 0.015: it would show


def test_chromatic_defocus_brings_a_near_plane_into_focus_in_blue():
    # Blue light focuses nearer: at 450 nm the eye (data at 555 nm) has ΔD_lca = +0.8 D of myopic
    # defocus, which cancels the −1/z of a plane at z = 1/ΔD_lca when A = 0.
    dlca = lca_defocus_d(450.0, 555.0)
    assert dlca == pytest.approx(0.8, abs=0.05)
    rgb = L.texture("astronaut", shape=(32, 32))
    scene = L.layered_scene([L.plane(rgb, depth_m=1.0 / dlca)], pixel_pitch_rad=PITCH)
    kw = dict(pupil_mm=6.0, accommodation_d=0.0, n_pupil=32)
    np.testing.assert_allclose(render_reference(scene, monochromatic_nm=450.0, **kw), rgb,
                               rtol=0, atol=1e-6)
    assert np.abs(render_reference(scene, monochromatic_nm=555.0, **kw) - rgb).max() > 0.05
    # With the spectrum, blue blurs least on this plane and red most.
    img = render_reference(scene, **kw)
    err = np.sqrt(np.mean((img - rgb) ** 2, axis=(0, 1)))
    assert err[2] < err[1] < err[0]
    # More wavelengths per pupil point or more pupil points: the same spectral limit.
    fine = render_reference(scene, pupil_mm=6.0, accommodation_d=0.0, n_pupil=2048)
    strata = render_reference(scene, pupil_mm=6.0, accommodation_d=0.0, n_pupil=256,
                              n_wavelengths=8)
    assert np.sqrt(np.mean((strata - fine) ** 2)) < 0.003  # measured 0.0015 (0.0037 with 256×1)


@pytest.mark.parametrize("interpolation", ["nearest", "bilinear"])
def test_tilted_plane_blurs_each_place_by_its_own_depth(interpolation):
    # Two bright columns on a plane tilted from 0.4 m (left) to 2 m (right), eye focused at
    # infinity: each column blurs like a fronto-parallel plane at its own depth.
    h, w = 24, 64
    rgb = np.zeros((h, w, 1), np.float32)
    rgb[:, [12, 50]] = 1.0
    tilted = L.tilted_plane(rgb, depth_first_m=0.4, depth_last_m=2.0)
    kw = dict(pupil_mm=4.0, accommodation_d=0.0, n_pupil=256, lca=False,
              interpolation=interpolation)
    img = render_reference(L.layered_scene([tilted], pixel_pitch_rad=PITCH), **kw)
    for col in (12, 50):
        line = np.zeros_like(rgb)
        line[:, col] = 1.0
        z = float(tilted.depth_map()[0, col])
        flat = render_reference(L.layered_scene([L.plane(line, depth_m=z)],
                                                pixel_pitch_rad=PITCH), **kw)
        near = slice(col - 10, col + 11)
        np.testing.assert_allclose(img[h // 2, near], flat[h // 2, near], rtol=0, atol=0.02)
    width = (img[h // 2, :, 0] > 0.01).reshape(2, -1).sum(axis=1)
    assert width[0] > 2 * width[1]  # the near column (2.5 D) blurs wider than the far (0.5 D)
    # A depth map that is not separable takes the general 2-D solver: same answer.
    depth = tilted.depth_map().copy()
    depth[0, 0] *= 1.0001
    general = render_reference(L.layered_scene([Layer(rgb, 1.0, depth)],
                                               pixel_pitch_rad=PITCH), **kw)
    np.testing.assert_allclose(general[1:], img[1:], rtol=0, atol=1e-5)


def test_flatten_composites_near_over_far_and_round_trips(tmp_path):
    h, w = 20, 30
    rng = np.random.default_rng(1)
    haze = rng.uniform(0, 1, (h, w)).astype(np.float32)
    near = L.occluder((h, w), depth_m=0.5, mask=haze, colour=(1.0, 0.5, 0.25), name="haze")
    mid = L.tilted_plane(L.texture("chelsea", shape=(h, w)), depth_first_m=0.8,
                         depth_last_m=1.6, alpha=0.5 * (np.arange(w) < 20), name="tilted")
    far = L.plane(L.texture("astronaut", shape=(h, w)), depth_m=math.inf, name="far")
    scene = L.layered_scene([near, mid, far], fov_deg=10.0, name="demo")
    flat = scene.flatten()
    a1, a2 = near.alpha[..., None], mid.alpha[..., None]
    expected = a1 * near.rgb + (1 - a1) * (a2 * mid.rgb + (1 - a2) * far.rgb)
    np.testing.assert_allclose(flat.rgb, expected, rtol=0, atol=1e-6)
    z = np.where(near.alpha >= 0.5, 0.5, np.where(mid.alpha >= 0.5, mid.depth_map(), np.inf))
    np.testing.assert_array_equal(flat.depth_m, z.astype(np.float32))
    assert flat.pixel_pitch_rad == scene.pixel_pitch_rad and flat.name == "demo"
    # A plain Scene as a layered one, flattened again: unchanged.
    again = LayeredScene.from_scene(flat).flatten()
    np.testing.assert_array_equal(again.rgb, flat.rgb)
    np.testing.assert_array_equal(again.depth_m, flat.depth_m)
    # Saved and loaded: the same layers.
    path = scene.save(tmp_path / "scene.npz")
    back = LayeredScene.load(path)
    assert [la.name for la in back.layers] == ["haze", "tilted", "far"]
    assert back.pixel_pitch_rad == scene.pixel_pitch_rad and back.name == "demo"
    for a, b in zip(scene.layers, back.layers, strict=True):
        np.testing.assert_array_equal(a.rgb, b.rgb)
        np.testing.assert_array_equal(a.alpha, b.alpha)
        np.testing.assert_array_equal(a.depth_map(), b.depth_map())
        assert a.is_flat == b.is_flat
    with pytest.raises(VrrInputError, match="already exists"):
        scene.save(path)
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(VrrInputError, match="not a vrr layered scene"):
        LayeredScene.load(tmp_path / "other.npz")


def test_a_plain_scene_is_rendered_as_its_one_visible_layer_and_says_so():
    layered = _three_layers(24, 32)
    flat = layered.flatten()
    lines = []
    with pytest.warns(SingleLayerWarning, match="one layer"):
        img = render_reference(flat, pupil_mm=3.0, focus_m=1.0, n_pupil=16, explain=lines.append)
    assert any("one layer" in line for line in lines)
    one = render_reference(LayeredScene.from_scene(flat), pupil_mm=3.0, focus_m=1.0, n_pupil=16)
    np.testing.assert_array_equal(img, one)


def test_what_the_command_line_passes_works_and_accommodates_like_simulate():
    scene = _three_layers(16, 20).flatten()
    lines, calls = [], []
    with pytest.warns(SingleLayerWarning):
        img = render_reference(
            scene, EYE, pupil_mm=4.0, focus_m=0.8, age_years=40, lca=True, keep_tilt=True,
            correct=True, sce=True, n_pupil=8, explain=lines.append,
            progress=lambda done, total: calls.append((done, total)))
    a, bf, amp = eye_state(EYE.corrected(), pupil_mm=4.0, focus_m=0.8, age_years=40)
    assert any(f"accommodation A = {a:.3f} D" in line and f"best focus {bf:+.3f} D" in line
               and f"amplitude {amp:g} D" in line for line in lines)
    assert img.shape == (16, 20, 3) and np.all(np.isfinite(img))
    assert calls[-1] == (8, 8) and len(calls) == 8
    assert any(line.startswith("diffraction: none") for line in lines)


def test_stiles_crawford_weights_favour_the_pupil_centre_and_keep_energy():
    rgb = np.zeros((41, 41, 1), np.float32)
    rgb[20, 20] = 1.0
    scene = L.layered_scene([L.plane(rgb, depth_m=0.5)], pixel_pitch_rad=PITCH)
    kw = dict(pupil_mm=6.0, accommodation_d=0.0, n_pupil=512, lca=False,
              monochromatic_nm=555.0)  # 2 D: a blur disc 36 px wide, its image of the pupil
    plain = render_reference(scene, **kw)[..., 0]
    sce = render_reference(scene, sce=True, **kw)[..., 0]
    r = np.hypot(*(np.indices((41, 41)) - 20))
    # the inner half of the disc is the inner half of the pupil (r ≤ 1.5 mm): with weights
    # η = 10^(−ρr²) it holds (1 − 10^(−ρ·1.5²)) / (1 − 10^(−ρ·3²)) of the energy, not 1/4
    rho = sce_rho(555.0)
    gain = (1 - 10 ** (-rho * 2.25)) / (1 - 10 ** (-rho * 9.0)) / 0.25
    assert sce[r < 9].sum() / plain[r < 9].sum() == pytest.approx(gain, rel=0.02)


def test_sample_set_and_diffraction_limits():
    x, y, xi = pupil_samples(500)
    assert np.all(x * x + y * y < 1) and np.all((xi >= 0) & (xi < 1))
    assert abs(x.mean()) < 0.01 and abs(y.mean()) < 0.01
    assert np.mean(x * x + y * y) == pytest.approx(0.5, abs=1e-3)  # equal areas
    x2, _, _ = pupil_samples(500, seed=7)
    assert not np.allclose(x, x2)
    np.testing.assert_array_equal(pupil_samples(500)[0], x)  # deterministic
    assert diffraction_blur_mrad(2.0, 550.0) == pytest.approx(0.671, abs=1e-3)
    assert diffraction_defocus_d(2.0, 550.0) == pytest.approx(0.3355, abs=1e-4)


def test_bad_input_names_the_parameter_and_value():
    scene = _three_layers(8, 8)
    kw = dict(pupil_mm=3.0, accommodation_d=0.0)
    for bad, match in [(dict(n_pupil=0), "n_pupil"), (dict(n_pupil=2.5), "n_pupil"),
                       (dict(n_wavelengths=0), "n_wavelengths"),
                       (dict(interpolation="cubic"), "interpolation.*nearest"),
                       (dict(seed=-1), "seed"), (dict(monochromatic_nm=200), "monochromatic_nm"),
                       (dict(progress=3), "progress")]:
        with pytest.raises(VrrInputError, match=match):
            render_reference(scene, **kw, **bad)
    with pytest.raises(VrrInputError, match="pupil_mm.*6 mm.*8"):
        render_reference(scene, EYE, pupil_mm=8.0, accommodation_d=0.0)
    with pytest.raises(VrrInputError, match="focus_m.*accommodation_d"):
        render_reference(scene, pupil_mm=3.0)
    with pytest.raises(VrrInputError, match="LayeredScene"):
        render_reference(np.zeros((4, 4, 3)), **kw)
    with pytest.raises(VrrInputError, match="aperture_mm"):
        thin_lens(scene, aperture_mm=0, focus_m=1.0)
    h, w = 8, 8
    with pytest.raises(VrrInputError, match="layer 0 .*behind layer 1.*near to far"):
        L.layered_scene([L.plane(np.ones((h, w)), depth_m=2.0),
                         L.plane(np.ones((h, w)), depth_m=1.0)], pixel_pitch_rad=PITCH)
    with pytest.raises(VrrInputError, match="alpha"):
        L.plane(np.ones((h, w)), depth_m=1.0, alpha=1.5)
    with pytest.raises(VrrInputError, match="depth_m"):
        L.plane(np.ones((h, w)), depth_m=-1.0)
    with pytest.raises(VrrInputError, match="NaN"):
        L.plane(np.full((h, w), np.nan), depth_m=1.0)
    with pytest.raises(VrrInputError, match="columns.*0 ≤ start < stop ≤ 8"):
        L.bar((h, w), depth_m=1.0, columns=(5, 12))
    with pytest.raises(VrrInputError, match="name.*astronaut"):
        L.texture("lena", shape=(h, w))
    with pytest.raises(VrrInputError, match="layers\\[1\\]"):
        L.layered_scene([L.plane(np.ones((h, w)), depth_m=1.0),
                         L.plane(np.ones((h, w + 1)), depth_m=2.0)], pixel_pitch_rad=PITCH)


def test_textures_are_linear_light_of_the_requested_size():
    colour = L.texture("astronaut", shape=(30, 50))
    grey = L.texture("astronaut", shape=(30, 50), channels=1)
    board = L.texture("checkerboard", shape=(16, 16))
    assert colour.shape == (30, 50, 3) and grey.shape == (30, 50, 1) and board.shape[2] == 3
    for t in (colour, grey, board):
        assert t.dtype == np.float32 and t.min() >= 0 and t.max() <= 1
    # linear light: the luminance of the decoded colours, not of the encoded ones
    np.testing.assert_allclose(grey[..., 0], colour @ np.float32([0.2126, 0.7152, 0.0722]),
                               rtol=0, atol=1e-6)
    assert np.mean(colour) < 0.3  # sRGB mid-tones decode dark (the encoded mean is ~0.4)
