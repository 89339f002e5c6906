"""Scenes: loaders, depth from disparity, the missing-depth policy, field of view, validation."""

import math

import numpy as np
import OpenImageIO as oiio
import pytest
from conftest import write_uint16_png

from vrr import color
from vrr.errors import VrrInputError
from vrr.scenes import io as vio
from vrr.scenes.scene import (
    MOTORCYCLE_CALIBRATION,
    Scene,
    demo_scene,
    disparity_to_depth_m,
    fill_missing_depth,
    load_scene,
    scene_from_arrays,
)


def _rng():
    return np.random.default_rng(7)  # fixed seed: reproducible random scenes


def _write_exr(path, pixels, names, attributes=None):
    pixels = np.asarray(pixels, dtype=np.float32)
    spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2], "float")
    spec.channelnames = tuple(names)
    for k, v in (attributes or {}).items():
        spec.attribute(k, v)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec)
    assert out.write_image(pixels)
    out.close()


# --- EXR with Z ----------------------------------------------------------------------------

def test_exr_rgbz_round_trip(tmp_path):
    rgb = _rng().random((5, 6, 3), dtype=np.float32) * 3  # HDR: above 1 is fine
    depth = _rng().uniform(0.25, 20, (5, 6)).astype(np.float32)
    depth[2, 3] = np.inf  # sky: infinitely far, kept
    vio.write_exr_rgbz(tmp_path / "s.exr", rgb, depth, fov_deg=50.0)
    scene = load_scene(tmp_path / "s.exr")
    np.testing.assert_array_equal(scene.rgb, rgb)
    np.testing.assert_array_equal(scene.depth_m, depth)
    assert scene.rgb.dtype == np.float32 and scene.depth_m.dtype == np.float32
    assert scene.encoding == "linear" and scene.name == "s"
    assert not scene.filled.any()
    assert scene.fov_deg == pytest.approx(50.0, rel=1e-6)
    assert scene.pixel_pitch_rad == pytest.approx(2 * math.tan(math.radians(25)) / 6, rel=1e-6)


def test_monochrome_exr_round_trip(tmp_path):
    grey = np.full((3, 4, 1), 0.3, dtype=np.float32)
    vio.write_exr_rgbz(tmp_path / "g.exr", grey, np.full((3, 4), 2.0), fov_deg=30)
    scene = load_scene(tmp_path / "g.exr")
    assert scene.rgb.shape == (3, 4, 1)
    np.testing.assert_array_equal(scene.rgb, grey)


@pytest.mark.parametrize("names", [("R", "G", "B", "Z"), ("R", "G", "B", "depth.Z"),
                                   ("rgba.R", "rgba.G", "rgba.B", "rgba.Z"),
                                   ("R", "G", "B", "ViewLayer.Depth.Z")])
def test_layered_channel_names(tmp_path, names):
    pixels = np.zeros((2, 3, 4), dtype=np.float32)
    pixels[..., :3] = [0.1, 0.2, 0.3]
    pixels[..., 3] = 4.5
    _write_exr(tmp_path / "l.exr", pixels, names)
    scene = load_scene(tmp_path / "l.exr", fov_deg=40)
    np.testing.assert_allclose(scene.rgb[0, 0], [0.1, 0.2, 0.3], rtol=1e-7, atol=0)
    np.testing.assert_array_equal(scene.depth_m, 4.5)


def test_exr_without_depth_says_how_to_give_one(tmp_path):
    vio.write_image(tmp_path / "c.exr", np.ones((2, 2, 3)))
    with pytest.raises(VrrInputError, match=r"c\.exr.*--depth"):
        load_scene(tmp_path / "c.exr", fov_deg=40)


# --- image + separate depth ----------------------------------------------------------------

def test_png_with_16bit_png_depth_and_scale(tmp_path):
    srgb_levels = np.array([[[0, 64, 128], [255, 255, 255], [10, 20, 30]]], dtype=np.float32)
    vio.write_image(tmp_path / "c.png", color.decode(srgb_levels / 255, "srgb"))
    write_uint16_png(tmp_path / "d.png", [[1000, 2500, 65535]])
    scene = load_scene(tmp_path / "c.png", depth=tmp_path / "d.png", depth_scale_m=0.001,
                       fov_deg=60)
    assert scene.encoding == "srgb"
    np.testing.assert_allclose(scene.rgb, color.decode(srgb_levels / 255, "srgb"),
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(scene.depth_m, [[1.0, 2.5, 65.535]], rtol=1e-6, atol=0)


def test_integer_depth_without_scale_is_an_error(tmp_path):
    vio.write_image(tmp_path / "c.png", np.ones((1, 3, 3)))
    write_uint16_png(tmp_path / "d.png", [[1, 2, 3]])
    with pytest.raises(VrrInputError, match=r"d\.png.*--depth-scale-m"):
        load_scene(tmp_path / "c.png", depth=tmp_path / "d.png", fov_deg=60)


def test_rgb_with_npy_depth(tmp_path):
    rgb = _rng().random((4, 3, 3), dtype=np.float32)
    vio.write_image(tmp_path / "c.exr", rgb)
    depth = np.linspace(1, 2, 12).reshape(4, 3)
    np.save(tmp_path / "d.npy", depth)
    scene = load_scene(tmp_path / "c.exr", depth=tmp_path / "d.npy", fov_deg=45)
    np.testing.assert_array_equal(scene.rgb, rgb)
    np.testing.assert_allclose(scene.depth_m, depth, rtol=1e-7, atol=0)
    # a float map in millimetres with a scale
    np.save(tmp_path / "mm.npy", depth * 1000)
    scene = load_scene(tmp_path / "c.exr", depth=tmp_path / "mm.npy", depth_scale_m=1e-3,
                       fov_deg=45)
    np.testing.assert_allclose(scene.depth_m, depth, rtol=1e-6, atol=0)


def test_depth_shape_mismatch_names_both_files(tmp_path):
    vio.write_image(tmp_path / "c.exr", np.ones((4, 3, 3)))
    np.save(tmp_path / "d.npy", np.ones((3, 4)))
    with pytest.raises(VrrInputError, match=r"d\.npy.*c\.exr"):
        load_scene(tmp_path / "c.exr", depth=tmp_path / "d.npy", fov_deg=45)


# --- disparity -----------------------------------------------------------------------------

def test_disparity_to_depth_formula():
    # Z[mm] = baseline·f/(d + doffs) = 100·1000/(40 + 10) = 2000 mm
    z = disparity_to_depth_m(40.0, baseline_mm=100.0, focal_px=1000.0, doffs_px=10.0)
    assert z.dtype == np.float32 and float(z) == pytest.approx(2.0, rel=1e-7)


def test_disparity_to_depth_nd_and_missing():
    d = np.array([[[40.0, np.inf], [np.nan, -10.0]], [[-np.inf, -11.0], [0.0, 90.0]]])
    z = disparity_to_depth_m(d, baseline_mm=100.0, focal_px=1000.0, doffs_px=10.0)
    assert z.shape == d.shape
    expected = np.array([[[2.0, np.nan], [np.nan, np.nan]], [[np.nan, np.nan], [10.0, 1.0]]])
    np.testing.assert_allclose(z, expected, rtol=1e-7, atol=0)  # NaNs must match too


@pytest.mark.parametrize("bad", [{"baseline_mm": 0.0}, {"baseline_mm": -1.0},
                                 {"focal_px": 0.0}, {"focal_px": np.nan},
                                 {"doffs_px": np.inf}])
def test_bad_calibration_is_refused(bad):
    kwargs = {"baseline_mm": 100.0, "focal_px": 1000.0, "doffs_px": 0.0, **bad}
    with pytest.raises(VrrInputError, match=next(iter(bad))):
        disparity_to_depth_m(np.ones(3), **kwargs)


def test_load_disparity_with_calibration(tmp_path):
    vio.write_image(tmp_path / "c.png", np.full((2, 3, 3), 0.5))
    disp = np.array([[40.0, 90.0, 15.0], [90.0, np.inf, 90.0]], dtype=np.float32)
    np.save(tmp_path / "disp.npy", disp)
    scene = load_scene(tmp_path / "c.png", disparity=tmp_path / "disp.npy", baseline_mm=100.0,
                       focal_px=1000.0, doffs_px=10.0)
    # 100·1000/(d + 10) mm; the inf pixel takes its nearest valid neighbours' 1.0 m (all three
    # at distance 1 hold d = 90, so no tie decides it)
    np.testing.assert_allclose(scene.depth_m, [[2.0, 1.0, 4.0], [1.0, 1.0, 1.0]], rtol=1e-6,
                               atol=0)
    np.testing.assert_array_equal(scene.filled, [[False] * 3, [False, True, False]])
    assert scene.pixel_pitch_rad == pytest.approx(1e-3, rel=1e-12)  # 1/focal_px


def test_disparity_from_pfm(tmp_path):
    vio.write_image(tmp_path / "c.png", np.full((2, 2, 3), 0.5))
    disp = np.array([[40.0, 90.0], [15.0, 190.0]], dtype=np.float32)
    with open(tmp_path / "disp.pfm", "wb") as f:  # PFM: bottom row first
        f.write(b"Pf\n2 2\n-1.0\n" + disp[::-1].astype("<f4").tobytes())
    scene = load_scene(tmp_path / "c.png", disparity=tmp_path / "disp.pfm", baseline_mm=100.0,
                       focal_px=1000.0, doffs_px=10.0)
    np.testing.assert_allclose(scene.depth_m, [[2.0, 1.0], [4.0, 0.5]], rtol=1e-6, atol=0)


def test_disparity_needs_calibration(tmp_path):
    vio.write_image(tmp_path / "c.png", np.full((2, 2, 3), 0.5))
    np.save(tmp_path / "disp.npy", np.ones((2, 2)))
    with pytest.raises(VrrInputError, match="--baseline-mm"):
        load_scene(tmp_path / "c.png", disparity=tmp_path / "disp.npy", focal_px=1000.0)


def test_options_that_do_not_apply_are_refused(tmp_path):
    vio.write_exr_rgbz(tmp_path / "s.exr", np.ones((2, 2, 3)), np.ones((2, 2)), fov_deg=40)
    np.save(tmp_path / "d.npy", np.ones((2, 2)))
    with pytest.raises(VrrInputError, match="baseline_mm"):
        load_scene(tmp_path / "s.exr", baseline_mm=100.0)
    with pytest.raises(VrrInputError, match="not both"):
        load_scene(tmp_path / "s.exr", depth=tmp_path / "d.npy", disparity=tmp_path / "d.npy")
    with pytest.raises(VrrInputError, match="drop"):
        load_scene("demo:motorcycle", fov_deg=30)


# --- the motorcycle demo -------------------------------------------------------------------

def test_motorcycle_demo():
    scene = load_scene("demo:motorcycle")
    assert scene.rgb.shape == (500, 741, 3) and scene.rgb.dtype == np.float32
    assert scene.encoding == "srgb" and scene.name == "motorcycle"
    assert not np.isnan(scene.depth_m).any() and np.isfinite(scene.depth_m).all()
    # Z = 193.001·994.978/(d + 31.086) mm over the ground-truth disparities 7.19–59.91 px
    assert 2.10 < scene.depth_m.min() < 2.12 and 5.00 < scene.depth_m.max() < 5.03
    assert scene.pixel_pitch_rad == pytest.approx(1 / MOTORCYCLE_CALIBRATION["focal_px"])
    assert scene.fov_deg == pytest.approx(40.85, abs=0.01)
    from skimage import data

    _, _, disp = data.stereo_motorcycle()
    np.testing.assert_array_equal(scene.filled, ~np.isfinite(disp))
    assert 0 < scene.filled.sum() < scene.filled.size // 5
    assert scene.rgb.min() >= 0 and scene.rgb.max() <= 1


def test_unknown_demo_lists_the_choices():
    with pytest.raises(VrrInputError, match="demo:motorcycle"):
        demo_scene("teapot")


# --- missing-depth policy ------------------------------------------------------------------

def test_fill_from_nearest_valid_neighbour():
    # Hand-made so that every pixel equally near a hole holds the same value: the expected
    # fill does not depend on how ties are broken.
    nan, inf = np.nan, np.inf
    d = np.array([[inf, 2.0, 2.0, 7.0, 7.0],
                  [2.0, nan, 2.0, 7.0, nan],
                  [2.0, 2.0, 2.0, 7.0, 7.0],
                  [5.0, 5.0, 5.0, 5.0, 5.0],
                  [5.0, 0.0, 5.0, 5.0, -inf]], dtype=np.float32)
    filled, mask = fill_missing_depth(d)
    expected = d.copy()
    expected[1, 1], expected[1, 4], expected[4, 1], expected[4, 4] = 2.0, 7.0, 5.0, 5.0
    np.testing.assert_array_equal(filled, expected)
    np.testing.assert_array_equal(np.argwhere(mask), [[1, 1], [1, 4], [4, 1], [4, 4]])
    assert filled[0, 0] == np.inf  # +inf is a valid depth (infinitely far): kept
    assert filled.dtype == np.float32


def test_fill_reaches_far_holes():
    d = np.full((5, 5), np.nan, dtype=np.float32)
    d[0, 0] = 1.0
    d[4, 4] = 9.0
    filled, mask = fill_missing_depth(d)
    assert filled[1, 0] == 1.0 and filled[0, 3] == 1.0
    assert filled[3, 4] == 9.0 and filled[4, 1] == 9.0
    assert mask.sum() == 23


def test_fill_one_dimensional_and_three_dimensional():
    line = np.array([np.nan, np.nan, 4.0, np.nan, 9.0, 9.0, 0.0])
    filled, mask = fill_missing_depth(line)
    np.testing.assert_array_equal(filled, [4, 4, 4, 4, 9, 9, 9])
    cube = np.full((2, 3, 4), np.nan)
    cube[1, 2, 3] = 1.5
    filled, mask = fill_missing_depth(cube)
    np.testing.assert_array_equal(filled, 1.5)
    assert mask.sum() == 23


@pytest.mark.parametrize("bad", [np.nan, 0.0, -1.0, -np.inf])
def test_all_missing_is_an_error(bad):
    with pytest.raises(VrrInputError, match="no pixel has a valid depth"):
        fill_missing_depth(np.full((3, 3), bad))


def test_all_missing_in_a_file_names_it(tmp_path):
    vio.write_image(tmp_path / "c.png", np.ones((2, 2, 3)))
    np.save(tmp_path / "zero.npy", np.zeros((2, 2)))
    with pytest.raises(VrrInputError, match=r"zero\.npy"):
        load_scene(tmp_path / "c.png", depth=tmp_path / "zero.npy", fov_deg=40)


def test_missing_depth_in_a_file_is_filled(tmp_path):
    depth = np.array([[1.0, np.nan, 1.0, 3.0, 3.0],
                      [0.0, 1.0, 1.0, 3.0, -4.0],
                      [1.0, 1.0, 1.0, 3.0, 3.0]], dtype=np.float32)
    _write_exr(tmp_path / "s.exr", np.dstack([np.ones((3, 5, 3)), depth]), "RGBZ",
               {vio.FOV_ATTRIBUTE: 30.0})
    scene = load_scene(tmp_path / "s.exr")
    assert scene.fov_deg == pytest.approx(30.0, rel=1e-6)  # from the file's vrr:fov_deg
    np.testing.assert_array_equal(np.argwhere(scene.filled), [[0, 1], [1, 0], [1, 4]])
    np.testing.assert_array_equal(scene.depth_m, [[1, 1, 1, 3, 3]] * 3)


# --- field of view -------------------------------------------------------------------------

def test_unknown_fov_says_pass_fov_deg(tmp_path):
    vio.write_exr_rgbz(tmp_path / "s.exr", np.ones((2, 2, 3)), np.ones((2, 2)))
    with pytest.raises(VrrInputError, match=r"s\.exr.*field of view unknown; pass --fov-deg"):
        load_scene(tmp_path / "s.exr")


def test_fov_argument_overrides_file_and_pitch_formula(tmp_path):
    vio.write_exr_rgbz(tmp_path / "s.exr", np.ones((2, 8, 3)), np.ones((2, 8)), fov_deg=30)
    scene = load_scene(tmp_path / "s.exr", fov_deg=90)
    assert scene.pixel_pitch_rad == pytest.approx(2 * math.tan(math.pi / 4) / 8, rel=1e-12)
    assert scene.fov_deg == pytest.approx(90.0, rel=1e-12)


@pytest.mark.parametrize("fov", [0.0, 180.0, -5.0, np.nan, 200.0])
def test_fov_out_of_range(tmp_path, fov):
    vio.write_exr_rgbz(tmp_path / "s.exr", np.ones((2, 2, 3)), np.ones((2, 2)))
    with pytest.raises(VrrInputError, match="0 and 180"):
        load_scene(tmp_path / "s.exr", fov_deg=fov)


def test_fov_and_focal_must_agree(tmp_path):
    vio.write_exr_rgbz(tmp_path / "s.exr", np.ones((2, 100, 3)), np.ones((2, 100)))
    fov = math.degrees(2 * math.atan(100 / (2 * 500.0)))
    scene = load_scene(tmp_path / "s.exr", fov_deg=fov, focal_px=500.0)
    assert scene.pixel_pitch_rad == pytest.approx(1 / 500.0, rel=1e-9)
    with pytest.raises(VrrInputError, match="disagrees"):
        load_scene(tmp_path / "s.exr", fov_deg=60, focal_px=500.0)


def test_bad_fov_attribute_names_the_file(tmp_path):
    _write_exr(tmp_path / "s.exr", np.ones((1, 1, 4)), "RGBZ", {vio.FOV_ATTRIBUTE: 400.0})
    with pytest.raises(VrrInputError, match=r"s\.exr.*vrr:fov_deg"):
        load_scene(tmp_path / "s.exr")


# --- colour validation ---------------------------------------------------------------------

@pytest.mark.parametrize("bad, message", [(np.nan, "NaN or infinite"), (np.inf, "NaN or infinite"),
                                          (-0.1, "negative")])
def test_invalid_colour_in_a_file(tmp_path, bad, message):
    pixels = np.ones((2, 2, 4), dtype=np.float32)
    pixels[1, 0, 1] = bad
    _write_exr(tmp_path / "s.exr", pixels, "RGBZ")
    with pytest.raises(VrrInputError, match=rf"s\.exr.*{message}"):
        load_scene(tmp_path / "s.exr", fov_deg=40)


def test_srgb_exr_is_decoded(tmp_path):
    pixels = np.ones((1, 1, 4), dtype=np.float32)
    pixels[..., :3] = 0.5
    _write_exr(tmp_path / "s.exr", pixels, "RGBZ", {"oiio:ColorSpace": "sRGB"})
    scene = load_scene(tmp_path / "s.exr", fov_deg=40)
    assert scene.encoding == "srgb"
    np.testing.assert_allclose(scene.rgb, color.decode(np.full((1, 1, 3), 0.5), "srgb"),
                               rtol=1e-6, atol=0)


# --- scene_from_arrays and Scene -----------------------------------------------------------

def test_scene_from_arrays():
    scene = scene_from_arrays(np.ones((3, 4)), np.full((3, 4), 2.0), fov_deg=20, name="flat")
    assert scene.rgb.shape == (3, 4, 1) and scene.filled is None
    assert scene.fov_deg == pytest.approx(20.0, rel=1e-12)
    same = scene_from_arrays(np.ones((3, 4, 3)), np.full((3, 4), 2.0),
                             pixel_pitch_rad=scene.pixel_pitch_rad)
    assert same.fov_deg == pytest.approx(20.0, rel=1e-12)


@pytest.mark.parametrize("kwargs, message", [
    ({}, "exactly one"),
    ({"fov_deg": 20, "pixel_pitch_rad": 0.01}, "exactly one"),
    ({"fov_deg": 180}, "0 and 180"),
    ({"pixel_pitch_rad": -0.01}, "pixel_pitch_rad"),
])
def test_scene_from_arrays_field_of_view_errors(kwargs, message):
    with pytest.raises(VrrInputError, match=message):
        scene_from_arrays(np.ones((2, 2, 3)), np.ones((2, 2)), **kwargs)


@pytest.mark.parametrize("rgb, depth, message", [
    (np.ones((2, 2, 3)), np.ones((2, 3)), "does not match"),
    (np.ones((2, 2, 4)), np.ones((2, 2)), "H×W×3"),
    (np.zeros((0, 2, 3)), np.ones((0, 2)), "non-empty"),
    (np.full((2, 2, 3), np.nan), np.ones((2, 2)), "NaN"),
    (-np.ones((2, 2, 3)), np.ones((2, 2)), "negative"),
    (np.ones((2, 2, 3)), np.full((2, 2), np.nan), "fill_missing_depth"),
    (np.ones((2, 2, 3)), np.zeros((2, 2)), "non-positive"),
])
def test_scene_validation(rgb, depth, message):
    with pytest.raises(VrrInputError, match=message):
        scene_from_arrays(rgb, depth, fov_deg=40)


def test_scene_allows_infinite_depth():
    scene = Scene(np.ones((1, 2, 3)), np.array([[1.0, np.inf]]), 0.01)
    assert scene.depth_m[0, 1] == np.inf and scene.depth_m.dtype == np.float32


def test_one_pixel_scene(tmp_path):
    vio.write_exr_rgbz(tmp_path / "p.exr", np.full((1, 1, 3), 0.5), np.full((1, 1), 3.0),
                       fov_deg=1.0)
    scene = load_scene(tmp_path / "p.exr")
    assert scene.rgb.shape == (1, 1, 3) and scene.depth_m.shape == (1, 1)
    assert scene.pixel_pitch_rad == pytest.approx(2 * math.tan(math.radians(0.5)), rel=1e-6)
    vio.write_image(tmp_path / "p.png", np.full((1, 1, 3), 0.5))
    np.save(tmp_path / "p.npy", np.full((1, 1), np.nan))
    with pytest.raises(VrrInputError, match="no pixel"):
        load_scene(tmp_path / "p.png", depth=tmp_path / "p.npy", fov_deg=1.0)


def test_missing_scene_file(tmp_path):
    with pytest.raises(VrrInputError, match=r"nope\.exr.*no such file"):
        load_scene(tmp_path / "nope.exr", fov_deg=40)


def test_resized_keeps_the_field_of_view_the_mean_colour_and_only_real_depths():
    h, w = 40, 60
    rgb = np.zeros((h, w, 3), np.float32)
    rgb[:, ::2] = 1.0  # a grating: its mean (0.5) survives shrinking, not its samples
    depth = np.where(np.arange(w)[None, :] < 25, 0.5, 4.0) * np.ones((h, 1))
    s = scene_from_arrays(rgb, depth, fov_deg=10.0)
    small = s.resized(width=15)
    assert small.rgb.shape == (10, 15, 3)
    assert small.fov_deg == pytest.approx(s.fov_deg, rel=1e-12)
    np.testing.assert_allclose(small.rgb.mean(), 0.5, atol=0.02)
    assert set(np.unique(small.depth_m)) <= {0.5, 4.0}  # no surface invented between them
    with pytest.raises(VrrInputError, match="width"):
        s.resized(width=0)
