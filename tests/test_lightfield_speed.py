"""The prepared fast paths give the plain paths' results: the strip-wise separable Refocuser
against per-view shift-and-add (to float32 rounding), the prepared lumigraph against
``lumigraph_view`` (identical) and a whole-frame NumPy lumigraph, the compiled forward warp
against NumPy's. No timing here: speed is in benchmarks/lightfield.py."""

import math

import numpy as np
import pytest
from reference_sampling import numpy_sample as sample

import vrr
from vrr.lightfield.depth import forward_warp_disparity
from vrr.lightfield.refocus import Refocuser, shift_and_add
from vrr.lightfield.views import OCCLUSION_TOLERANCE_PX, LumigraphViewer, levoy_view, lumigraph_view
from vrr.scenes.layers import bar, layered_scene, plane, texture

H, W = 30, 44


def _lf(views=5, baseline_mm=20.0):
    far = plane(texture("brick", shape=(H, W)), depth_m=4.0)
    near = bar((H, W), depth_m=1.0, columns=(16, 27), rgb=texture("astronaut", shape=(H, W)))
    scene = layered_scene([near, far], pixel_pitch_rad=0.01)
    return vrr.lightfield_from_layers(scene, views=views, baseline_mm=baseline_mm,
                                      focus_distance_m=2.0)


@pytest.mark.parametrize("aperture", ["disc", "square", "gaussian"])
def test_refocuser_strips_and_threads_equal_per_view_shifting(aperture):
    """Strips of 7 rows (the last one short) on 2 threads, whole and fractional shifts, shifts
    of several pixels at the edges, shifts wider than the frame (0.05 m: 39 px a view step
    against 44 px: every tap an edge pixel), and one view alone."""
    lf = _lf()
    fast = Refocuser(lf, threads=2, strip_px=7)
    for focus, a in [(1.0, 45.0), (2.0, 90.0), (0.3, 90.0), (math.inf, 30.0), (1.3, 5.0),
                     (0.05, 90.0)]:
        want = shift_and_add(lf, focus_m=focus, aperture_mm=a, aperture=aperture)
        got = fast.refocus(focus_m=focus, aperture_mm=a, aperture=aperture)
        np.testing.assert_allclose(got, want, atol=2e-6, rtol=0)


def test_refocuser_whole_pixel_shifts_are_exact_copies():
    """b = 20 mm, F = 2 m, f_px = 100: a focus at 1 m moves the views 1 px per step, so every
    view is a whole-pixel slice and a single view refocused is that view's copy, exactly."""
    lf = _lf()
    assert lf.disparity_px(1.0) == pytest.approx(1.0)
    one = Refocuser(lf).refocus(focus_m=1.0, aperture_mm=1.0)
    np.testing.assert_array_equal(one, lf.centre_view)


def _numpy_forward_warp(d, sx, sy):
    """The forward warp in NumPy (vrr's first implementation, landing points in float64): the
    reference for the compiled one."""
    d = np.asarray(d, np.float32)
    h, w = d.shape
    cols, rows = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    u, v = cols - sx * d.astype(np.float64), rows + sy * d.astype(np.float64)
    out = np.full(h * w, -np.inf, np.float32)
    for du in (np.floor(u), np.ceil(u)):
        for dv in (np.floor(v), np.ceil(v)):
            ok = (du >= 0) & (du < w) & (dv >= 0) & (dv < h)
            np.maximum.at(out, dv[ok].astype(np.intp) * w + du[ok].astype(np.intp), d[ok])
    out = out.reshape(h, w)
    holes = ~np.isfinite(out)
    while holes.any():
        padded = np.pad(np.where(holes, np.inf, out), 1, mode="edge")
        around = np.min([padded[1 + a:h + 1 + a, 1 + b:w + 1 + b] for a in (-1, 0, 1)
                         for b in (-1, 0, 1)], axis=0)
        fill = holes & np.isfinite(around)
        if not fill.any():
            break
        out[fill] = around[fill]
        holes &= ~fill
    out[holes] = d[holes]
    return out


def test_the_compiled_forward_warp_equals_the_numpy_splat():
    """Nearest surface first, cracks closed, disocclusions filled from behind ring by ring:
    exactly NumPy's result on dyadic disparities (every landing point exact, whole-pixel ones
    included), and on arbitrary ones wherever no landing point lies within rounding of a pixel
    boundary (all but a few pixels); a shift that throws everything off the frame keeps the
    centre map."""
    rng = np.random.default_rng(3)
    d = np.full((23, 31), -0.5, np.float32)
    d[5:15, 8:14] = 2.25  # a near block: occludes, and leaves a disocclusion beside it
    d[12:20, 20:27] = np.round(rng.uniform(-1, 3, (8, 7)) * 8) / 8  # a rough, stretched patch
    for sx, sy in [(1.0, 0.0), (-2.5, 1.75), (0.25, -3.0), (4.0, 4.0)]:
        np.testing.assert_array_equal(forward_warp_disparity(d, steps_x=sx, steps_y=sy),
                                      _numpy_forward_warp(d, sx, sy))
    smooth = rng.uniform(-2, 3, (40, 50)).astype(np.float32)
    got = forward_warp_disparity(smooth, steps_x=0.37, steps_y=-1.29)
    assert np.mean(got == _numpy_forward_warp(smooth, 0.37, -1.29)) > 0.999
    far = d + 4  # every disparity ≥ 3.5 px: a shift of 100 steps throws all off the frame
    np.testing.assert_array_equal(forward_warp_disparity(far, steps_x=100.0, steps_y=0.0), far)


def _plain_lumigraph(lf, x_mm, y_mm, k=4):
    """The lumigraph as first written: every candidate view warped and sampled over the whole
    frame by vrr.lightfield.resample.sample (the reference for the prepared viewer)."""
    disparity = lf.disparity_px(lf.depth_m).astype(np.float32)
    sx, sy = x_mm / lf.baseline_mm, y_mm / lf.baseline_mm
    target = _numpy_forward_warp(disparity, sx, sy)
    h, w = lf.height, lf.width
    cols, rows = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    pos = lf.positions_mm() / lf.baseline_mm
    order = sorted((float(np.hypot(pos[r, c, 0] - sx, pos[r, c, 1] - sy)), r, c)
                   for r in range(lf.rows) for c in range(lf.cols))[:4 * k + 4]
    visible, where = [], []
    for _, r, c in order:  # nearest first, until every pixel has k + 1 visible views
        u = cols + (sx - pos[r, c, 0]) * target
        v = rows - (sy - pos[r, c, 1]) * target
        where.append((u, v))
        own = _numpy_forward_warp(disparity, pos[r, c, 0], pos[r, c, 1])
        seen = sample(own[..., None], u, v)[..., 0]
        inside = (u >= -0.5) & (u <= w - 0.5) & (v >= -0.5) & (v <= h - 0.5)
        visible.append((seen <= target + OCCLUSION_TOLERANCE_PX) & inside)
        if np.sum(visible, axis=0).min() > k:
            break
    order = order[:len(visible)]
    visible = np.array(visible)
    dist = np.array([d for d, _, _ in order], np.float32)
    rank = np.cumsum(visible, axis=0)
    beyond = np.where((rank == k + 1) & visible, dist[:, None, None], np.inf).min(axis=0)
    beyond = np.where(np.isfinite(beyond), beyond, dist[-1] + 1.0).astype(np.float32)
    out = np.zeros((h, w, lf.channels), np.float32)
    total = np.zeros((h, w), np.float32)
    for i, (d, r, c) in enumerate(order):
        wk = np.where(visible[i] & (d < beyond), np.maximum(0, 1 - d / beyond) / (d + 1e-3), 0)
        out += wk[..., None].astype(np.float32) * sample(lf.views[r, c], *where[i])
        total += wk.astype(np.float32)
    none = total <= 0
    out[none] = sample(lf.views[order[0][1], order[0][2]], *where[0])[none]
    total[none] = 1.0
    return out / total[..., None]


@pytest.mark.parametrize("threads", [1, 2])
def test_prepared_lumigraph_equals_plain_per_view_sampling(threads):
    """One viewer for several positions (its per-view maps reused; the compiled pass per pixel,
    on one thread and on two over strips) gives the plain whole-frame NumPy computation's
    images, to 1e-6, and lumigraph_view's exactly; content moves 3 px per view step against the
    far plane, so views are occluded and disoccluded near the bar."""
    lf = _lf(baseline_mm=30.0)
    viewer = LumigraphViewer(lf, threads=threads)
    for x, y in [(15.0, 15.0), (-37.0, 12.0), (60.0, -60.0), (15.0, 15.0), (0.0, 0.0)]:
        got = viewer.view(x_mm=x, y_mm=y)
        np.testing.assert_allclose(got, _plain_lumigraph(lf, x, y), atol=1e-6, rtol=0)
        np.testing.assert_array_equal(got, lumigraph_view(lf, x_mm=x, y_mm=y))
    assert len(viewer.own_maps) > 4


def test_levoy_on_the_camera_plane_is_the_weighted_sum_of_its_views():
    """On the camera plane (z = 0) every pixel's rays share one (s, t): Levoy–Hanrahan without
    the prefilter is the four nearest views blended by bilinear weights."""
    lf = _lf()
    x, y = 7.0, -3.0  # 0.35 and −0.15 view steps
    want = (0.65 * 0.85 * lf.views[2, 2] + 0.35 * 0.85 * lf.views[2, 3]
            + 0.65 * 0.15 * lf.views[3, 2] + 0.35 * 0.15 * lf.views[3, 3])
    np.testing.assert_allclose(levoy_view(lf, x_mm=x, y_mm=y, prefilter=False), want,
                               atol=1e-6)


@pytest.mark.parametrize("cubic", [False, True])
def test_compiled_sampling_equals_numpy_sampling(cubic):
    """vrr.lightfield.resample.sample (compiled) against its NumPy original, at random points
    inside and well outside the frame, on whole-pixel points, on a one-pixel-wide image, on a
    one-channel (H, W) image, with coordinates that broadcast; and a NaN coordinate reads the
    frame's first pixel instead of an arbitrary address."""
    from vrr.lightfield.resample import sample as compiled

    rng = np.random.default_rng(4)
    img = rng.random((17, 23, 3), dtype=np.float32)
    u = rng.uniform(-4, 27, size=(40, 9)).astype(np.float32)
    v = rng.uniform(-4, 21, size=(40, 9)).astype(np.float32)
    u[0], v[0] = np.arange(9), np.arange(9)  # whole pixels
    for image, uu, vv in [(img, u, v), (img[:, :1], u, v), (img, u[:, :1], v[:1, :])]:
        np.testing.assert_allclose(compiled(image, uu, vv, cubic=cubic),
                                   sample(image, *np.broadcast_arrays(uu, vv), cubic=cubic),
                                   atol=2e-6, rtol=0)
    np.testing.assert_allclose(compiled(img[..., 0], u, v, cubic=cubic),
                               sample(img[..., :1], u, v, cubic=cubic)[..., 0], atol=2e-6, rtol=0)
    nan = compiled(img, np.array([np.nan], np.float32), np.array([np.nan], np.float32),
                   cubic=cubic)
    assert np.isfinite(nan).all()


def test_a_fractional_box_weights_its_ends_by_their_part():
    """A box 1.5 px wide over an impulse: the centre pixel whole and a quarter pixel on each
    side, normalised: (0.25, 1, 0.25)/1.5; along the other axis untouched; a
    uniform image stays uniform up to the frame's edge (edges replicated); 1 px is a copy."""
    from vrr.lightfield.resample import box_blur

    img = np.zeros((5, 7, 2), np.float32)
    img[2, 3] = 1.0
    out = box_blur(img, 1.5, 1)
    np.testing.assert_allclose(out[2, 2:5, 0], np.array([0.25, 1.0, 0.25]) / 1.5, atol=1e-7)
    assert out[2, :, 0].sum() == pytest.approx(1.0) and not out[[0, 1, 3, 4]].any()
    np.testing.assert_allclose(box_blur(np.ones((4, 6, 3)), 3.7, 0), 1.0, atol=1e-6)
    np.testing.assert_array_equal(box_blur(img, 1.0, 0), img)
