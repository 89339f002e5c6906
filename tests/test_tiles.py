"""Tiled rendering equals the untiled render: small tiles forced on a small image."""

import math

import numpy as np
import pytest

from vrr.errors import VrrInputError
from vrr.methods.slices import simulate
from vrr.optics.eye import Eye
from vrr.scenes.scene import scene_from_arrays


def _scene(seed=0, h=70, w=90):
    rng = np.random.default_rng(seed)
    rgb = np.kron(rng.uniform(0.05, 0.95, (h // 5 + 1, w // 5 + 1, 3)), np.ones((5, 5, 1)))
    rgb = rgb[:h, :w].astype(np.float32)
    cols = np.arange(w)[None, :] * np.ones((h, 1))
    depth = 1.0 / np.interp(cols, [0, w - 1], [2.5, 0.4])  # a receding plane, 0.4–2.5 m
    depth[20:45, 30:55] = 0.6  # an occluder in front of it
    return scene_from_arrays(rgb, depth.astype(np.float32),
                             pixel_pitch_rad=3.0 * math.pi / (180 * 60))


@pytest.mark.parametrize("tile", [16, 33])
def test_small_tiles_equal_the_untiled_render(tile):
    s = _scene()
    eye = Eye.from_file("wavefronts/indiana_60_OD_r01.csv")
    whole = simulate(s, eye, pupil_mm=4.0, focus_m=1.0)
    tiled = simulate(s, eye, pupil_mm=4.0, focus_m=1.0, tile_px=tile)
    np.testing.assert_allclose(tiled, whole, atol=2e-5)


def test_tile_size_is_checked():
    with pytest.raises(VrrInputError, match="tile_px"):
        simulate(_scene(h=10, w=10), None, pupil_mm=3.0, focus_m=1.0, tile_px=0)


def test_tiles_far_smaller_than_their_margin_are_refused_with_the_smallest_useful_tile():
    """A 1 px tile with a margin of tens of pixels renders the frame thousands of times over
    (the motorcycle at --tile-px 1 ran for hours): refused at once, naming a tile that works."""
    s = _scene()
    eye = Eye.from_file("wavefronts/indiana_60_OD_r01.csv")
    with pytest.raises(VrrInputError, match=r"`tile_px` 1: .* times over; give a tile of at "
                                            r"least \d+ px") as err:
        simulate(s, eye, pupil_mm=4.0, focus_m=1.0, tile_px=1)
    least = int(str(err.value).split("at least ")[1].split()[0])
    assert least > 2
    simulate(_scene(h=40, w=40), eye, pupil_mm=4.0, focus_m=1.0, tile_px=least)  # accepted
