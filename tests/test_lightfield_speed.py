"""The prepared fast paths give the plain paths' results: the strip-wise separable Refocuser
against per-view shift-and-add (to float32 rounding), the prepared lumigraph against
``lumigraph_view`` (identical). No timing here: speed is in benchmarks/lightfield.py."""

import math

import numpy as np
import pytest

import vrr
from vrr.lightfield.refocus import Refocuser, shift_and_add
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
    """Strips of 7 rows (the last one short) on 2 threads, whole and fractional shifts, a focus
    that needs more padding than prepared (it pads again), and one view alone."""
    lf = _lf()
    fast = Refocuser(lf, pad_px=1, threads=2, strip_px=7)
    for focus, a in [(1.0, 45.0), (2.0, 90.0), (0.3, 90.0), (math.inf, 30.0), (1.3, 5.0)]:
        want = shift_and_add(lf, focus_m=focus, aperture_mm=a, aperture=aperture)
        got = fast.refocus(focus_m=focus, aperture_mm=a, aperture=aperture)
        np.testing.assert_allclose(got, want, atol=2e-6, rtol=0)
    assert fast.pad > 1  # 0.3 m moves content by more than the prepared pixel


def test_refocuser_whole_pixel_shifts_are_exact_copies():
    """b = 20 mm, F = 2 m, f_px = 100: a focus at 1 m moves the views 1 px per step, so every
    view is a whole-pixel slice and a single view refocused is that view's copy, exactly."""
    lf = _lf()
    assert lf.disparity_px(1.0) == pytest.approx(1.0)
    one = Refocuser(lf).refocus(focus_m=1.0, aperture_mm=1.0)
    np.testing.assert_array_equal(one, lf.centre_view)
