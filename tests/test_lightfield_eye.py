"""A measured eye looking through a light field (issue 12 §3, docs/conventions.md §16 and §21).

Oracles: a plane at the light field's zero-disparity depth (every view the same image) through a
perfect eye is the image convolved with the geometric PSF of its defocus, the pixel-integrated
disc; through a measured eye (aberrations, chromatic defocus, Stiles–Crawford) it is exactly what
vrr.reference traces with the same rays; a layered light field through the eye matches
vrr.reference on the same layers.
"""

import math

import numpy as np
import pytest
from reference_sampling import numpy_sample as sample
from scipy import ndimage

from vrr.errors import VrrInputError
from vrr.lightfield.depth import forward_warp_disparity
from vrr.lightfield.eye import diffraction_note, pupil_average, see_through, warped_view_at
from vrr.lightfield.field import LightField
from vrr.lightfield.synthetic import layered_view, lightfield_from_layers
from vrr.methods.reference import render_reference
from vrr.optics.camera import disc_kernel
from vrr.optics.eye import Eye
from vrr.optics.eye_optics import EyeOptics
from vrr.scenes.layers import bar, layered_scene, plane, texture

EYE_FILE = "wavefronts/case_myope_-3D.csv"


def _texture(h=48, w=48):
    return texture("camera", shape=(h, w))


def test_a_plane_through_a_perfect_eye_is_its_image_convolved_with_the_geometric_psf():
    img = _texture(32, 32)
    pitch = 1e-3  # rad per pixel
    optics = EyeOptics(None, pupil_mm=5.0, accommodation_d=1.0, lca=False)
    f = 2.0  # the plane lies at the zero-disparity depth: every view is the same image
    out = pupil_average(lambda x, y: img, optics.rays(512, channels=3), shape=img.shape,
                        focal_px=1 / pitch, focus_distance_m=f, accommodation_d=1.0,
                        shift="nearest")
    diameter = 5.0 * abs(1.0 - 1 / f) * 1e-3 / pitch  # 2.5 px
    kernel = disc_kernel(diameter)
    expected = np.stack([ndimage.convolve(img[:, :, c].astype(np.float64), kernel, mode="nearest")
                         for c in range(3)], axis=2)
    err = np.abs(out - expected)
    assert np.sqrt(np.mean(err ** 2)) < 2e-3 * np.ptp(img)
    # and not the unblurred image, nor a disc twice as wide
    assert np.sqrt(np.mean((img - expected) ** 2)) > 10 * np.sqrt(np.mean(err ** 2))
    wide = np.stack([ndimage.convolve(img[:, :, c].astype(np.float64), disc_kernel(2 * diameter),
                                      mode="nearest") for c in range(3)], axis=2)
    assert np.sqrt(np.mean((wide - expected) ** 2)) > 5 * np.sqrt(np.mean(err ** 2))


@pytest.mark.parametrize("options", [dict(), dict(sce=True, keep_tilt=True)])
def test_a_plane_through_a_measured_eye_is_what_the_reference_traces(options):
    """Same rays, same rule (∇W in pupil axes, patient view, LCA, SCE): equal to float error."""
    img = _texture(40, 56)
    pitch = 0.6e-3
    eye = Eye.from_file(EYE_FILE)
    scene = layered_scene([plane(img, depth_m=1.5)], pixel_pitch_rad=pitch)
    a = 0.4
    ref = render_reference(scene, eye, pupil_mm=4.0, accommodation_d=a, n_pupil=64, **options)
    optics = EyeOptics(eye, pupil_mm=4.0, accommodation_d=a, **options)
    out = pupil_average(lambda x, y: img, optics.rays(64, channels=3), shape=img.shape,
                        focal_px=1 / pitch, focus_distance_m=1.5, accommodation_d=a,
                        shift="nearest")
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-5)
    # the eye's aberration matters here: the mirrored eye (OD ↔ OS) gives another image
    mirrored = EyeOptics(eye.mirrored(), pupil_mm=4.0, accommodation_d=a, **options)
    other = pupil_average(lambda x, y: img, mirrored.rays(64, channels=3), shape=img.shape,
                          focal_px=1 / pitch, focus_distance_m=1.5, accommodation_d=a,
                          shift="nearest")
    assert np.abs(other - ref).max() > 0.02


def test_exact_views_of_layers_through_the_eye_match_the_reference():
    """The definition itself (views from every pupil point, exact) against vrr.reference's
    displaced layers: they differ only by where sub-pixel positions are rounded."""
    h = w = 48
    bg = plane(_texture(h, w), depth_m=3.0)
    fg = bar((h, w), depth_m=0.6, columns=(18, 28), colour=(0.9, 0.2, 0.1))
    scene = layered_scene([fg, bg], fov_deg=3.0)
    optics = EyeOptics(None, pupil_mm=4.0, accommodation_d=1 / 3.0)
    f = 3.0  # the background has zero disparity: its views need no interpolation
    out = pupil_average(lambda x, y: layered_view(scene, x_mm=x, y_mm=y, focus_distance_m=f),
                        optics.rays(96, channels=3), shape=(h, w, 3),
                        focal_px=1 / scene.pixel_pitch_rad, focus_distance_m=f,
                        accommodation_d=optics.accommodation_d, shift="nearest")
    ref = render_reference(scene, None, pupil_mm=4.0, accommodation_d=1 / 3.0, n_pupil=96,
                           interpolation="bilinear")
    rms = float(np.sqrt(np.mean((out - ref) ** 2)))
    assert rms < 0.01
    # the foreground's blurred edge shows the background through it (not the bar's colour)
    assert np.abs(out[:, 17, 1] - ref[:, 17, 1]).mean() < 0.02


def test_the_pupil_must_fit_the_camera_grid():
    views = np.ones((3, 3, 8, 8, 3), np.float32)
    field = LightField(views, 1.0, 1e-3, 2.0)
    with pytest.raises(VrrInputError, match="span only ±1 × ±1 mm"):
        see_through(field, None, pupil_mm=3.0, accommodation_d=0.5, views="nearest")
    with pytest.raises(VrrInputError, match="`views` must be one of"):
        see_through(field, None, pupil_mm=2.0, accommodation_d=0.5, views="magic")
    with pytest.raises(VrrInputError, match="takes no option 'step_d'"):
        see_through(field, None, pupil_mm=2.0, accommodation_d=0.5, step_d=0.1)
    with pytest.raises(VrrInputError, match="must be a vrr.LightField"):
        see_through(views, None, pupil_mm=2.0, accommodation_d=0.5)


def test_a_uniform_world_stays_uniform_through_the_nearest_views():
    views = np.full((5, 5, 16, 16, 3), 0.25, np.float32)
    field = LightField(views, 1.0, 1e-3, 2.0)
    out = see_through(field, Eye.from_file(EYE_FILE), pupil_mm=4.0, accommodation_d=1.0,
                      views="nearest", n_pupil=32, sce=True)
    assert out.dtype == np.float32 and out.shape == (16, 16, 3)
    np.testing.assert_allclose(out, 0.25, rtol=1e-6)


def test_the_nearest_views_are_shift_and_add_over_the_data_views_in_the_pupil():
    h = w = 32
    scene = layered_scene([bar((h, w), depth_m=0.5, columns=(12, 18)),
                           plane(_texture(h, w), depth_m=2.0)], fov_deg=4.0)
    field = lightfield_from_layers(scene, views=3, baseline_mm=1.5, focus_distance_m=2.0)
    out = see_through(field, None, pupil_mm=3.0, accommodation_d=0.5, views="nearest",
                      n_pupil=200, lca=False)
    # every ray sits at one of the 9 views (or fewer, inside the 1.5 mm radius): the image is a
    # weighted mean of the views themselves, each sheared to zero parallax at 2 m (= F: no shear)
    flat = field.views.reshape(9, h, w, 3)
    assert out.min() >= flat.min(axis=0).min() - 1e-6
    weights, *_ = np.linalg.lstsq(flat.reshape(9, -1).T.astype(np.float64),
                                  out.ravel().astype(np.float64), rcond=None)
    fitted = (flat.reshape(9, -1).T @ weights).reshape(out.shape)
    np.testing.assert_allclose(fitted, out, rtol=0, atol=1e-4)
    assert math.isclose(weights.sum(), 1.0, abs_tol=1e-3)


def test_the_diffraction_note_weighs_the_airy_disc_against_a_pixel():
    assert "below a pixel" in diffraction_note(6.0, 1e-3)  # 0.23 mrad against 1 mrad
    note = diffraction_note(2.0, 0.1e-3)  # 0.68 mrad against 0.1 mrad
    assert "6.8 pixels" in note and "not modelled" in note


def _run(capsys, *argv):
    from vrr.cli.main import main

    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def lf_file(tmp_path):
    from vrr.lightfield.formats import write_npy_lightfield

    scene = layered_scene([bar((24, 24), depth_m=0.8, columns=(9, 14)),
                           plane(_texture(24, 24), depth_m=2.0)], fov_deg=3.0)
    field = lightfield_from_layers(scene, views=5, baseline_mm=1.0, focus_distance_m=2.0)
    path = tmp_path / "lf.npy"
    write_npy_lightfield(path, field)
    return path, field


def test_vrr_simulate_lightfield_writes_what_see_through_renders(tmp_path, capsys, lf_file):
    from vrr.scenes.io import read_image

    path, field = lf_file
    out = tmp_path / "eye.exr"
    code, _, err = _run(capsys, "simulate", "--lightfield", str(path), "--eye", EYE_FILE,
                        "--pupil-mm", "3", "--accommodation-d", "1", "--views", "nearest",
                        "--n-pupil", "16", "--explain", "--quiet", "--out", str(out))
    assert code == 0, err
    assert "diffraction: not modelled" in err and "Airy disc" in err
    expected = see_through(field, Eye.from_file(EYE_FILE), pupil_mm=3.0, accommodation_d=1.0,
                           views="nearest", n_pupil=16)
    np.testing.assert_allclose(read_image(out)[0], expected, rtol=0, atol=1e-6)


@pytest.mark.parametrize(("extra", "message"), [
    (["--pupil-mm", "6"], "span only ±2 × ±2 mm"),
    (["--pupil-mm", "3", "--fov-deg", "3"], "--fov-deg: it does not apply to --lightfield"),
    (["--pupil-mm", "3", "--scene", "demo:motorcycle"], "give one of them"),
    (["--pupil-mm", "3", "--optics", "thinlens"], "vrr lightfield refocus"),
])
def test_vrr_simulate_lightfield_mistakes_are_one_line(tmp_path, capsys, lf_file, extra, message):
    path, _ = lf_file
    code, _, err = _run(capsys, "simulate", "--lightfield", str(path), "--accommodation-d",
                        "1", "--views", "nearest", "--quiet", "--out", str(tmp_path / "o.png"),
                        *extra)
    assert code == 2
    assert message in err and err.count("\n") == 1


def test_the_cubic_shift_keeps_content_in_focus_sharp():
    """A plane at the accommodation distance but off the light field's zero-disparity plane: each
    view holds it at a fractional parallax that the shear cancels. Read by cubic convolution the
    average stays the plane itself (a smooth pattern: Keys's kernel is nearly exact); rounded to
    the nearest pixel it is blurred by the half-pixel jitter."""
    h, w, pitch, f_lf, a = 32, 40, 1e-3, 1.0, 0.5
    cols = np.arange(w)[None, :, None]
    rows = np.arange(h)[:, None, None]

    def pattern(dc, dr):
        return (0.5 + 0.4 * np.sin(2 * np.pi * (cols - dc) / 9.0) * np.cos(
            2 * np.pi * (rows - dr) / 11.0)) * np.ones((1, 1, 3))

    k = 1e-3 / pitch
    g = 1.0 / 2.0 - 1.0 / f_lf  # the plane at 2 m = 1/A, parallax against F = 1 m

    def view_from(x, y):  # a point of the plane moves by (−x, +y)·k·g in the view from (x, y)
        return pattern(-x * k * g, y * k * g).astype(np.float32)

    optics = EyeOptics(None, pupil_mm=4.0, accommodation_d=a, lca=False)
    rays = optics.rays(128, channels=3)
    common = dict(shape=(h, w, 3), focal_px=1 / pitch, focus_distance_m=f_lf, accommodation_d=a)
    cubic = pupil_average(view_from, rays, shift="cubic", **common)
    nearest = pupil_average(view_from, rays, shift="nearest", **common)
    sharp = pattern(0.0, 0.0)[2:-2, 2:-2]
    err_cubic = np.abs(cubic[2:-2, 2:-2] - sharp).max()
    err_nearest = np.abs(nearest[2:-2, 2:-2] - sharp).max()
    assert err_cubic < 3e-3 and err_cubic < 0.2 * err_nearest, (err_cubic, err_nearest)


def test_the_eye_through_a_layered_light_field_matches_the_reference_on_the_layers():
    """vrr.reference traces the layers themselves (512 rays); the light field holds 5×5 exact
    views 1 mm apart and the eye sees through them with 64 rays (the default, warped views).
    Stated error: RMS < 0.009 of the range (measured 0.0061); at the occlusion edges it beats
    slicing the centre view with its depth (measured 0.0074 against 0.0087)."""
    from vrr.methods.compare import edge_band, errors
    from vrr.methods.slices import simulate
    from vrr.scenes.scene import scene_from_arrays

    h = w = 40
    scene = layered_scene([bar((h, w), depth_m=0.5, columns=(16, 24),
                               rgb=texture("coffee", shape=(h, w))),
                           plane(_texture(h, w), depth_m=2.0)], pixel_pitch_rad=1.5e-3)
    field = lightfield_from_layers(scene, views=5, baseline_mm=1.0, focus_distance_m=1.0)
    eye = Eye.from_file(EYE_FILE)
    opts = dict(pupil_mm=4.0, accommodation_d=0.5, correct=True)
    ref = render_reference(scene, eye, n_pupil=512, interpolation="bilinear", seed=3, **opts)
    band = edge_band(field.depth_m, width_px=4)
    seen = errors(see_through(field, eye, n_pupil=64, **opts), ref, band=band)
    assert seen["rms"] < 0.009
    flat = scene_from_arrays(field.centre_view, field.depth_m, pixel_pitch_rad=1.5e-3)
    sliced = errors(simulate(flat, eye, **opts), ref, band=band)
    assert seen["band_rms"] < sliced["band_rms"]


def _numpy_warped_view(field, disparity, x, y, dcol, drow, tolerance=0.35):
    """warped_view_at's view in NumPy (its first implementation, whole-frame samples by
    vrr.lightfield.resample.sample): the reference for the compiled pass."""
    r0, c0 = field.centre_index
    b = field.baseline_mm
    sx, sy = x / b, y / b
    cols, rows = np.meshgrid(np.arange(field.width, dtype=np.float32),
                             np.arange(field.height, dtype=np.float32))
    u, v = cols + np.float32(dcol), rows + np.float32(drow)
    d = sample(forward_warp_disparity(disparity, steps_x=sx, steps_y=sy)[..., None], u, v)[..., 0]
    near = sorted(((kx, ky) for kx in (math.floor(sx), math.floor(sx) + 1)
                   for ky in (math.floor(sy), math.floor(sy) + 1)
                   if abs(kx) <= c0 and abs(ky) <= r0),
                  key=lambda k: (k[0] - sx) ** 2 + (k[1] - sy) ** 2)[:2]
    out = hidden = None
    for kx, ky in near:
        uk, vk = u + np.float32(sx - kx) * d, v - np.float32(sy - ky) * d
        own = sample(forward_warp_disparity(disparity, steps_x=kx, steps_y=ky)[..., None],
                     uk, vk)[..., 0]
        img = sample(field.views[r0 - ky, c0 + kx], uk, vk, cubic=True)
        if out is None:
            out, hidden = img, own > d + tolerance
        else:
            sees = hidden & ~(own > d + tolerance)
            out[sees] = img[sees]
    return out


def test_the_compiled_warped_views_equal_numpy_sampling():
    """The eye's default views (the nearest data view carried to the pupil point by depth, the
    second-nearest where the nearest sees an occluder), compiled, against whole-frame NumPy
    samples: to float32 rounding, at pupil points between views, on a data view, and with
    shifts that reach past the frame; the bar moves 4.5 px per view step against the far plane,
    so the second view is read beside it (48 pixels at the first point)."""
    h, w = 24, 32
    far = plane(texture("brick", shape=(h, w)), depth_m=4.0)
    near = bar((h, w), depth_m=1.0, columns=(12, 20), rgb=texture("astronaut", shape=(h, w)))
    field = lightfield_from_layers(layered_scene([near, far], pixel_pitch_rad=0.01), views=5,
                                   baseline_mm=60.0, focus_distance_m=2.0)
    disparity = field.disparity_px(field.depth_m).astype(np.float32)
    view_at = warped_view_at(field, disparity)
    for x, y, dcol, drow in [(26.0, -16.0, 0.3, -0.6), (-82.0, 44.0, -2.5, 1.25),
                             (60.0, 0.0, 0.0, 0.0), (104.0, 110.0, 40.0, -3.7)]:
        want = _numpy_warped_view(field, disparity, x, y, dcol, drow)
        np.testing.assert_allclose(view_at(x, y, dcol, drow), want, atol=2e-6, rtol=0)


def test_the_compiled_cubic_shift_equals_cubic_sampling():
    """A view moved by a constant offset (the eye's shear and aberration of one ray), compiled,
    is vrr.lightfield.resample.sample's cubic convolution at every pixel + the offset: to float32
    rounding, fractional and whole offsets, one reaching past the frame (edge pixels)."""
    from vrr.lightfield.warp import cubic_shift

    img = texture("astronaut", shape=(21, 26))
    cols, rows = np.meshgrid(np.arange(26, dtype=np.float32), np.arange(21, dtype=np.float32))
    for dcol, drow in [(0.3, -0.45), (-2.0, 1.0), (7.6, -30.2), (0.0, 0.0)]:
        want = sample(img, cols + np.float32(dcol), rows + np.float32(drow), cubic=True)
        np.testing.assert_allclose(cubic_shift(img, dcol, drow), want, atol=2e-6, rtol=0)
        np.testing.assert_allclose(cubic_shift(img[:, :, 1:2], dcol, drow), want[:, :, 1:2],
                                   atol=2e-6, rtol=0)
