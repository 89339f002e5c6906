"""Heidrich et al.'s image-based lens model on light fields (issue 12 §2).

Oracles: with an ideal thin lens every film point's rays meet at its conjugate point on the focal
plane, the model is exact and the image is the thin-lens camera's (vrr.reference's thin lens on
the same layers, and Isaksen-style refocusing); the irradiance of a uniform field falls off as
cos⁴θ; with a real lens (the double Gauss) the model approaches the exact trace as cells are
split.
"""

import math

import numpy as np
import pytest

from vrr.errors import VrrInputError
from vrr.lightfield.field import LightField
from vrr.lightfield.heidrich import (
    LensCamera,
    exact_image,
    film_cells,
    heidrich_image,
    radiance,
)
from vrr.lightfield.synthetic import lightfield_from_layers
from vrr.methods.reference import thin_lens as reference_thin_lens
from vrr.optics.lens import read_lens, thin_lens
from vrr.scenes.layers import bar, layered_scene, plane, texture

H = W = 40


@pytest.fixture(scope="module")
def scene():
    return layered_scene([bar((H, W), depth_m=0.8, columns=(15, 23), colour=(0.9, 0.2, 0.1)),
                          plane(texture("camera", shape=(H, W)), depth_m=2.0)], fov_deg=4.0)


@pytest.fixture(scope="module")
def field(scene):
    return lightfield_from_layers(scene, views=9, baseline_mm=0.5, focus_distance_m=2.0)


def _rms(a, b):
    return float(np.sqrt(np.mean((np.asarray(a, np.float64) - b) ** 2)))


def test_an_ideal_thin_lens_has_its_centres_of_projection_on_the_focal_plane(field):
    lens = thin_lens(50.0, aperture_mm=4.0)
    camera = LensCamera.place(lens, field, focus_m=1.5)
    cells = film_cells(camera, camera.rear_samples(32), cell_px=20)
    assert len(cells.cells) == 4  # nothing to split: the model is exact
    assert cells.fit_error_mrad < 1e-3 and cells.interpolation_error_mrad < 1e-3  # float error
    np.testing.assert_allclose(cells.centres[:, 2], -1500.0, rtol=1e-6)
    # the conjugate of film pixel (row, col) is where the centre view sees that pixel at 1.5 m
    (r, c), i = next(iter(cells.index.items()))
    x = (c - (W - 1) / 2) * field.pixel_pitch_rad * 1500.0
    y = -(r - (H - 1) / 2) * field.pixel_pitch_rad * 1500.0
    np.testing.assert_allclose(cells.centres[i, :2], [x, y], rtol=1e-6, atol=1e-9)


def test_heidrich_with_an_ideal_thin_lens_is_the_thin_lens_camera(scene, field):
    lens = thin_lens(50.0, aperture_mm=4.0)
    model = heidrich_image(field, lens, focus_m=2.0, n_rays=64)
    exact = exact_image(field, lens, focus_m=2.0, n_rays=64)
    assert _rms(model, exact) < 5e-4  # the same rays: only float error and cos⁴ interpolation
    camera = reference_thin_lens(scene, aperture_mm=4.0, focus_m=2.0, n_pupil=256,
                                 interpolation="bilinear")
    assert _rms(model, camera) < 3e-3  # light-field interpolation and pupil sampling
    # the foreground bar (0.8 m) is blurred by its circle of confusion, the background sharp
    blurred = reference_thin_lens(scene, aperture_mm=8.0, focus_m=2.0, n_pupil=256,
                                  interpolation="bilinear")
    assert _rms(model, blurred) > 5 * _rms(model, camera)


def test_heidrich_with_an_ideal_thin_lens_is_shift_and_add_refocusing(field):
    """Isaksen's refocusing with the same aperture, written out: every view inside the aperture,
    sheared so that the focal plane has zero parallax, averaged (the model reads the light field
    between views by interpolation, so the views here are dense against the blur)."""
    lens = thin_lens(50.0, aperture_mm=4.0)
    focus = 1.0
    model = heidrich_image(field, lens, focus_m=focus, n_rays=256)
    xy = field.positions_mm().reshape(-1, 2)
    inside = np.hypot(xy[:, 0], xy[:, 1]) <= 2.0 + 1e-9
    rr, cc = np.meshgrid(np.arange(H, dtype=float), np.arange(W, dtype=float), indexing="ij")
    acc = 0.0
    for x, y in xy[inside]:
        dcol, drow = field.shift_px(x, y, focus)  # where the focal plane moves in that view
        acc = acc + radiance(field, np.full_like(cc, x), np.full_like(cc, y), cc + dcol,
                             rr + drow)
    refocused = acc / inside.sum()
    assert _rms(model, refocused) < 4e-3
    far = np.stack([np.roll(refocused, k, axis=1) for k in (-2, 2)]).mean(axis=0)
    assert _rms(model, far) > 3 * _rms(model, refocused)


def test_a_uniform_field_falls_off_as_cos4(field):
    white = field.with_views(np.ones_like(field.views))
    wide = LightField(white.views, 0.5, math.radians(30.0) / W, 2.0)  # a 30° field
    image = exact_image(wide, thin_lens(50.0, aperture_mm=2.0), focus_m=2.0, n_rays=64)
    assert image[H // 2, W // 2, 0] == pytest.approx(1.0, abs=2e-3)
    # the model interpolates only which rays pass; the weights it computes per pixel
    model = heidrich_image(wide, thin_lens(50.0, aperture_mm=2.0), focus_m=2.0, n_rays=64)
    np.testing.assert_allclose(model, image, rtol=0, atol=1e-5)
    for r, c in ((0, 0), (H // 2, 0), (5, 30)):
        tx = (c - (W - 1) / 2) * wide.pixel_pitch_rad
        ty = (r - (H - 1) / 2) * wide.pixel_pitch_rad
        cos = 1.0 / math.sqrt(1.0 + tx * tx + ty * ty)
        assert image[r, c, 0] == pytest.approx(cos ** 4, rel=5e-3)


def test_the_double_gauss_model_approaches_the_exact_trace_as_cells_split(scene):
    wide = layered_scene(scene.layers, fov_deg=30.0)
    field = lightfield_from_layers(wide, views=5, baseline_mm=3.0, focus_distance_m=2.0)
    lens = read_lens("double-gauss-50mm")
    exact = exact_image(field, lens, focus_m=2.0, stop_mm=8.0, n_rays=48)
    coarse = heidrich_image(field, lens, focus_m=2.0, stop_mm=8.0, n_rays=48, cell_px=20,
                            max_error_mrad=100.0)
    fine = heidrich_image(field, lens, focus_m=2.0, stop_mm=8.0, n_rays=48, cell_px=20,
                          max_error_mrad=0.2)
    assert _rms(fine, exact) < 0.6 * _rms(coarse, exact)
    assert _rms(fine, exact) < 0.01
    # a real lens: the rays from one film point do not meet in one point (its aberrations)
    camera = LensCamera.place(lens.with_stop(8.0), field, focus_m=2.0)
    assert film_cells(camera, camera.rear_samples(48), cell_px=20).fit_error_mrad > 0.05


def test_a_lens_wider_than_the_camera_grid_is_refused_with_a_stop_that_fits(field):
    lens = read_lens("double-gauss-50mm")
    with pytest.raises(VrrInputError, match=r"±2 mm; stop it down to at most 2\.75 mm"):
        heidrich_image(field, lens, focus_m=2.0)
    with pytest.raises(VrrInputError, match="focus at infinity"):
        exact_image(field, thin_lens(50.0, aperture_mm=2.0), focus_m=math.inf)


def _lens_command(argv):
    import argparse

    from vrr.cli.lightfield_eye import add_lens

    parser = argparse.ArgumentParser()
    add_lens(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def test_vrr_lightfield_lens_writes_the_model_image(tmp_path, field):
    from vrr.lightfield.formats import write_npy_lightfield
    from vrr.scenes.io import read_image

    path = tmp_path / "lf.npy"
    write_npy_lightfield(path, field)
    lens_file = tmp_path / "ideal.lens"  # a plano-convex lens the camera grid can hold
    lens_file.write_text("radius_mm thickness_mm nd aperture_mm\n51.7 2 1.517 6\n"
                         "inf 0.5 air 6\nstop 0 air 3.5\n", encoding="utf-8")
    out = tmp_path / "lens.exr"
    assert _lens_command(["lens", str(path), "--lens", str(lens_file), "--focus-m", "2",
                          "--n-rays", "16", "--quiet", "--out", str(out)]) == 0
    expected = heidrich_image(field, read_lens(lens_file), focus_m=2.0, n_rays=16)
    np.testing.assert_allclose(read_image(out)[0], expected, rtol=0, atol=1e-6)
    with pytest.raises(VrrInputError, match="exists"):
        _lens_command(["lens", str(path), "--lens", str(lens_file), "--focus-m", "2",
                       "--out", str(out)])
