"""The light-field methods against exact answers: refocus (Isaksen, shift-and-add, the fast path)
and the thin-lens depth of field, new views (bilinear, Levoy–Hanrahan, the lumigraph) against
held-back exact views, and depth from the plane sweep."""

import math

import numpy as np
import pytest

import vrr
from vrr.lightfield.depth import estimate_disparity
from vrr.lightfield.refocus import Refocuser, refocus, shift_and_add
from vrr.lightfield.synthetic import layered_view
from vrr.lightfield.views import bilinear_view, levoy_view, lumigraph_view
from vrr.scenes.layers import bar, layered_scene, occluder, plane, texture

H, W = 32, 48
PITCH = 0.01  # f_px = 100


def _bars(baseline_mm, focus_m=4.0):
    """A textured bar at 1 m (columns 18–30) over a textured plane at 4 m."""
    far = plane(texture("brick", shape=(H, W)), depth_m=4.0)
    near = bar((H, W), depth_m=1.0, columns=(18, 30), rgb=texture("astronaut", shape=(H, W)))
    scene = layered_scene([near, far], pixel_pitch_rad=PITCH)
    return scene, vrr.lightfield_from_layers(scene, views=5, baseline_mm=baseline_mm,
                                             focus_distance_m=focus_m)


@pytest.mark.parametrize("method", ["isaksen", "levoy"])
def test_refocus_at_a_layer_makes_it_sharp_and_equal_to_its_view(method):
    """b = 40/3 mm: the bar at 1 m moves 1 px per view step against the plane at F = 4 m, so
    refocused at 1 m every view puts it back on the centre view's pixels exactly."""
    scene, lf = _bars(40.0 / 3.0)
    assert lf.disparity_px(1.0) == pytest.approx(1.0)
    out = refocus(lf, focus_m=1.0, aperture_mm=4 * lf.baseline_mm, method=method)
    centre = lf.centre_view
    inner = np.s_[3:-3, 21:27]  # the bar, away from its edges and the frame's (2 px of shift)
    np.testing.assert_allclose(out[inner], centre[inner], atol=2e-5)
    # the far plane is blurred: no longer its view
    assert np.abs(out[:, 2:12] - centre[:, 2:12]).mean() > 0.01


def test_a_focal_surface_on_the_scene_s_depth_puts_everything_in_focus():
    """Isaksen's focal surface: focused on the depth map itself (tilt-shift focus taken to its
    end), both layers are sharp at once and the image is the centre view, away from the bar's
    edges (where the aperture sees around it)."""
    scene, lf = _bars(40.0 / 3.0)
    out = refocus(lf, focus_m=lf.depth_m, aperture_mm=4 * lf.baseline_mm)
    centre = lf.centre_view
    for part in (np.s_[3:-3, 21:27], np.s_[3:-3, 3:13], np.s_[3:-3, 36:45]):
        np.testing.assert_allclose(out[part], centre[part], atol=2e-5)
    plain = refocus(lf, focus_m=1.0, aperture_mm=4 * lf.baseline_mm)
    assert np.abs(plain[3:-3, 3:13] - centre[3:-3, 3:13]).mean() > 0.01


def test_the_fast_path_equals_shift_and_add():
    _, lf = _bars(20.0, focus_m=2.0)
    fast = Refocuser(lf, threads=2)
    for focus, aperture in [(1.0, 40.0), (3.0, 80.0), (math.inf, 60.0)]:
        np.testing.assert_allclose(fast.refocus(focus_m=focus, aperture_mm=aperture,
                                                aperture="square"),
                                   shift_and_add(lf, focus_m=focus, aperture_mm=aperture,
                                                 aperture="square"), atol=2e-6)


def _point_scene():
    mask = np.zeros((H, W), bool)
    mask[H // 2, W // 2] = True
    dot = occluder((H, W), depth_m=1.0, mask=mask, colour=(1.0, 1.0, 1.0))
    black = plane(np.zeros((H, W, 3), np.float32), depth_m=4.0)
    return layered_scene([dot, black], pixel_pitch_rad=PITCH)


def _spread(img):
    """Per-axis RMS width of an image's light about its centroid, px."""
    p = img[..., 1] / img[..., 1].sum()
    rows, cols = np.mgrid[:H, :W]
    cy, cx = (p * rows).sum(), (p * cols).sum()
    return math.sqrt((p * (cols - cx) ** 2).sum()), math.sqrt((p * (rows - cy) ** 2).sum())


@pytest.mark.parametrize("aperture, second_moment, apertures", [
    ("disc", 1 / 16, (2, 4)), ("square", 1 / 12, (2, 4)), ("gaussian", 1 / 16, (2, 3))])
def test_depth_of_field_follows_the_thin_lens(aperture, second_moment, apertures):
    """A point at 1 m refocused at 4 m spreads over the aperture's shape scaled to
    D = A/b·|d(1 m) − d(4 m)| px (the thin lens: D = A/1000·f_px·|1/z − 1/F′|): per axis a
    variance of D²/16 for a disc, D²/12 for a square, (D/4)² for the Gaussian (σ = A/4). The
    point's own size and the resampling add a constant, which the difference between two
    apertures removes. b = 40 mm: the point moves 3 px between neighbouring views."""
    lf = vrr.lightfield_from_layers(_point_scene(), views=5, baseline_mm=40.0,
                                    focus_distance_m=4.0)
    variances, sizes = [], []
    for steps in apertures:
        a_mm = steps * lf.baseline_mm
        d_px = a_mm / 1000 * lf.focal_px * (1 / 1.0 - 1 / 4.0)
        assert d_px == pytest.approx(steps * lf.disparity_px(1.0))
        sx, sy = _spread(refocus(lf, focus_m=4.0, aperture_mm=a_mm, aperture=aperture))
        assert sx == pytest.approx(sy, rel=1e-3)
        variances.append(sx**2)
        sizes.append(d_px)
    want = second_moment * (sizes[1] ** 2 - sizes[0] ** 2)
    assert variances[1] - variances[0] == pytest.approx(want, rel=0.06)


def _interior_mask(lf, x_mm, y_mm):
    """Pixels no view between the centre and (x, y) uncovers: away from the bar's edges by the
    largest shift."""
    shift = max(abs(x_mm), abs(y_mm)) / lf.baseline_mm * abs(lf.disparity_px(1.0)) + 3
    cols = np.arange(W)
    ok = (np.abs(cols - 18) > shift) & (np.abs(cols - 30) > shift)
    return np.broadcast_to(ok[None, :], (H, W)) & (np.arange(H)[:, None] > 3) & \
        (np.arange(H)[:, None] < H - 4)


def _psnr(a, b, mask):
    return 10 * math.log10(1.0 / np.mean((a[mask] - b[mask]) ** 2))


def test_the_lumigraph_with_exact_depth_reproduces_a_held_back_view():
    """Halfway between four views, where neighbouring views are 1–2 px apart (b = 40 mm; the
    layers are bilinear interpolants, so blending views less than a pixel apart would be exact):
    with the exact depth the lumigraph is within 0.05 (PSNR ≥ 40 dB) of the exact view wherever
    nothing is disoccluded, and ≥ 8 dB better there than blending the four views."""
    scene, lf = _bars(40.0, focus_m=2.0)
    x, y = 20.0, -20.0
    exact = layered_view(scene, x_mm=x, y_mm=y, focus_distance_m=2.0)
    mask = _interior_mask(lf, x, y)
    got = lumigraph_view(lf, x_mm=x, y_mm=y)
    assert np.abs(got - exact)[mask].max() < 0.05
    assert _psnr(got, exact, mask) >= 40
    assert _psnr(got, exact, mask) >= _psnr(bilinear_view(lf, x_mm=x, y_mm=y), exact, mask) + 8
    # at a data view's position it gives that view back
    np.testing.assert_allclose(lumigraph_view(lf, x_mm=40.0, y_mm=0.0), lf.views[2, 3],
                               atol=1e-3)


def test_levoy_without_the_prefilter_is_quadrilinear_and_sees_magnified_when_moved_in():
    _, lf = _bars(20.0, focus_m=2.0)
    np.testing.assert_allclose(levoy_view(lf, x_mm=7.0, y_mm=3.0, prefilter=False),
                               bilinear_view(lf, x_mm=7.0, y_mm=3.0), atol=1e-6)
    # a plane at the focus distance seen from 500 mm in front of the camera plane (F = 2 m):
    # magnified by F/(F − z) = 4/3 about the frame's centre
    tex = texture("coffee", shape=(H, W))
    flat = vrr.lightfield_from_layers(layered_scene([plane(tex, depth_m=2.0)],
                                                    pixel_pitch_rad=PITCH),
                                      views=3, baseline_mm=5.0, focus_distance_m=2.0)
    moved = levoy_view(flat, x_mm=0.0, y_mm=0.0, z_mm=500.0, prefilter=False)
    cx, cy = (W - 1) / 2, (H - 1) / 2
    u = cx + (np.arange(W) - cx) * 0.75  # the pixel u' of the new view sees centre pixel u
    v = cy + (np.arange(H) - cy) * 0.75
    want = np.stack([[np.interp(uu, np.arange(W), tex[int(vv), :, 1]) for uu in u]
                     for vv in v])
    whole = np.isclose(v, np.round(v))
    np.testing.assert_allclose(moved[whole, :, 1], want[whole], atol=1e-5)


def test_the_plane_sweep_finds_the_disparities_of_the_test_scene():
    """On the bars scene (disparities +0.6 and −0.3 px per view step) the sweep is within 0.1 px
    on ≥ 85 % of the pixels (docs/lightfield.md reports the same measure)."""
    _, lf = _bars(10.0, focus_m=2.0)
    true = lf.disparity_px(lf.depth_m)
    est = estimate_disparity(lf)
    assert np.mean(np.abs(est - true) < 0.1) >= 0.85
