"""Image files through OpenImageIO: encodings, bit depths, atomic and refusing writes."""

import numpy as np
import OpenImageIO as oiio
import pytest

from vrr import color
from vrr.errors import VrrInputError
from vrr.scenes import io as vio


def _rng():
    return np.random.default_rng(20240611)  # fixed seed: reproducible random test images


def _ls(folder):
    return sorted(p.name for p in folder.iterdir())


# --- sRGB files ----------------------------------------------------------------------------

def test_png_srgb_round_trip_within_one_level(tmp_path):
    linear = _rng().random((6, 7, 3), dtype=np.float32)
    out = vio.write_image(tmp_path / "a.png", linear)
    pixels, names, meta = vio.read_image(out)
    assert pixels.dtype == np.float32 and pixels.shape == (6, 7, 3)
    assert names == ["R", "G", "B"]
    assert meta["encoding"] == "srgb" and meta["integer"] and meta["pixel_type"] == "uint8"
    encoded = color.encode(linear, "srgb")
    np.testing.assert_allclose(pixels, encoded, rtol=0, atol=0.5 / 255 + 1e-6)
    np.testing.assert_allclose(color.decode(pixels, "srgb"), linear, rtol=0, atol=1.2 / 255)


def test_every_8bit_level_survives_decode_then_encode(tmp_path):
    levels = np.arange(256, dtype=np.float32).reshape(16, 16, 1) / 255.0
    linear = color.decode(levels, "srgb")
    vio.write_image(tmp_path / "levels.png", linear)
    pixels, names, _ = vio.read_image(tmp_path / "levels.png", integer_counts=True)
    assert names == ["Y"]
    np.testing.assert_array_equal(pixels, levels * 255.0)


def test_tiff_is_16bit_srgb(tmp_path):
    linear = _rng().random((5, 4, 3), dtype=np.float32)
    vio.write_image(tmp_path / "a.tif", linear)
    counts, _, meta = vio.read_image(tmp_path / "a.tif", integer_counts=True)
    assert meta["pixel_type"] == "uint16" and meta["encoding"] == "srgb"
    np.testing.assert_array_equal(counts, np.rint(color.encode(linear, "srgb") * 65535))


def test_clipping_only_at_quantisation(tmp_path):
    hdr = np.array([[[4.0, -0.5, 0.25]]], dtype=np.float32)
    vio.write_image(tmp_path / "a.png", hdr)
    png, _, _ = vio.read_image(tmp_path / "a.png", integer_counts=True)
    np.testing.assert_array_equal(png[0, 0], [255, 0, np.rint(color.encode(0.25, "srgb") * 255)])
    vio.write_image(tmp_path / "a.exr", hdr)
    exr, _, _ = vio.read_image(tmp_path / "a.exr")
    np.testing.assert_array_equal(exr, hdr)


def test_linear_png_is_tagged_linear(tmp_path):
    linear = np.array([[[0.0, 0.5, 1.0]]], dtype=np.float32)
    vio.write_image(tmp_path / "lin.png", linear, encoding="linear")
    counts, _, meta = vio.read_image(tmp_path / "lin.png", integer_counts=True)
    assert meta["encoding"] == "linear"
    np.testing.assert_array_equal(counts[0, 0], [0, 128, 255])


def test_alpha_is_not_encoded(tmp_path):
    rgba = np.ones((2, 2, 4), dtype=np.float32)
    rgba[..., :3] = 0.2
    vio.write_image(tmp_path / "a.png", rgba)
    counts, names, _ = vio.read_image(tmp_path / "a.png", integer_counts=True)
    assert names == ["R", "G", "B", "A"]
    np.testing.assert_array_equal(counts[..., 3], 255)
    np.testing.assert_array_equal(counts[..., 0], np.rint(color.encode(0.2, "srgb") * 255))


def test_jpeg_writes_and_reads_srgb(tmp_path):
    grey = np.full((8, 8, 3), 0.18, dtype=np.float32)
    vio.write_image(tmp_path / "a.jpg", grey)
    pixels, _, meta = vio.read_image(tmp_path / "a.jpg")
    assert meta["encoding"] == "srgb"
    np.testing.assert_allclose(pixels, color.encode(grey, "srgb"), rtol=0, atol=2 / 255)


def test_jpeg_refuses_four_channels(tmp_path):
    with pytest.raises(VrrInputError, match="a.jpg"):
        vio.write_image(tmp_path / "a.jpg", np.zeros((2, 2, 4)))
    assert _ls(tmp_path) == []


# --- EXR -----------------------------------------------------------------------------------

def test_exr_keeps_float_values_exactly(tmp_path):
    values = np.array([[[0.0, 1e-8, 1.0], [3.5, 1e6, 0.123456789]]], dtype=np.float32)
    vio.write_image(tmp_path / "a.exr", values)
    pixels, names, meta = vio.read_image(tmp_path / "a.exr")
    assert meta["encoding"] == "linear" and not meta["integer"] and meta["pixel_type"] == "float"
    assert names == ["R", "G", "B"]
    np.testing.assert_array_equal(pixels, values)
    assert _ls(tmp_path) == ["a.exr"]  # no temporary file left beside it


def test_exr_half_option(tmp_path):
    values = _rng().random((3, 3, 3), dtype=np.float32) * 100
    vio.write_image(tmp_path / "h.exr", values, half=True)
    pixels, _, meta = vio.read_image(tmp_path / "h.exr")
    assert meta["pixel_type"] == "half"
    np.testing.assert_array_equal(pixels, values.astype(np.float16).astype(np.float32))
    with pytest.raises(VrrInputError, match="float16"):
        vio.write_image(tmp_path / "big.exr", np.full((1, 1, 3), 1e6), half=True)


def test_exr_rgbz_keeps_depth_float32_and_fov(tmp_path):
    rgb = _rng().random((4, 5, 3), dtype=np.float32)
    depth = np.linspace(0.3, 7.0, 20, dtype=np.float32).reshape(4, 5)
    depth[0, 0] = np.inf  # infinitely far is a legitimate depth
    alpha = np.ones((4, 5), dtype=np.float32)
    vio.write_exr_rgbz(tmp_path / "s.exr", rgb, depth, alpha=alpha, fov_deg=42.5, half=True)
    pixels, names, meta = vio.read_image(tmp_path / "s.exr")
    assert names == ["R", "G", "B", "A", "Z"]
    np.testing.assert_array_equal(pixels[..., 4], depth)
    np.testing.assert_array_equal(pixels[..., :3], rgb.astype(np.float16).astype(np.float32))
    assert meta["attributes"][vio.FOV_ATTRIBUTE] == pytest.approx(42.5)


def test_exr_rgbz_rejects_nan_depth_as_a_bug(tmp_path):
    depth = np.ones((2, 2), dtype=np.float32)
    depth[1, 1] = np.nan
    with pytest.raises(RuntimeError) as info:
        vio.write_exr_rgbz(tmp_path / "s.exr", np.zeros((2, 2, 3)), depth)
    assert not isinstance(info.value, VrrInputError)
    assert _ls(tmp_path) == []


# --- refusals and atomicity ----------------------------------------------------------------

@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_pixels_are_an_internal_error(tmp_path, bad):
    pixels = np.zeros((2, 2, 3), dtype=np.float32)
    pixels[0, 1, 2] = bad
    with pytest.raises(RuntimeError) as info:
        vio.write_image(tmp_path / "a.png", pixels)
    assert not isinstance(info.value, VrrInputError)
    assert _ls(tmp_path) == []


def test_refuses_to_overwrite_without_force(tmp_path):
    target = tmp_path / "a.png"
    vio.write_image(target, np.zeros((2, 2, 3)))
    before = target.read_bytes()
    with pytest.raises(VrrInputError, match="--force"):
        vio.write_image(target, np.ones((2, 2, 3)))
    assert target.read_bytes() == before
    vio.write_image(target, np.ones((2, 2, 3)), force=True)
    pixels, _, _ = vio.read_image(target)
    np.testing.assert_array_equal(pixels, 1.0)
    assert _ls(tmp_path) == ["a.png"]


def test_refuses_to_write_over_an_input(tmp_path):
    src = tmp_path / "in.exr"
    vio.write_image(src, np.full((2, 2, 3), 0.5))
    before = src.read_bytes()
    with pytest.raises(VrrInputError, match="input"):
        vio.write_image(src, np.zeros((2, 2, 3)), force=True, inputs=[src])
    assert src.read_bytes() == before


def test_no_temporary_file_left_when_writing_fails(tmp_path, monkeypatch):
    def broken(path, *args):
        path.write_bytes(b"half an image")
        raise OSError("disk full")

    monkeypatch.setattr(vio, "_write_oiio", broken)
    # a full disk is the user's to fix: a VrrInputError naming the file (exit 2 on the CLI)
    with pytest.raises(VrrInputError, match=r"a\.exr: writing failed \(disk full\)"):
        vio.write_image(tmp_path / "a.exr", np.zeros((2, 2, 3)))
    assert _ls(tmp_path) == []


def test_unsupported_extension_names_the_file(tmp_path):
    with pytest.raises(VrrInputError, match=r"a\.bmp"):
        vio.write_image(tmp_path / "a.bmp", np.zeros((2, 2, 3)))


def test_bad_encoding_lists_the_choices(tmp_path):
    with pytest.raises(VrrInputError, match="auto, linear, srgb"):
        vio.write_image(tmp_path / "a.png", np.zeros((2, 2, 3)), encoding="gamma")


# --- reading -------------------------------------------------------------------------------

def test_unreadable_file_is_a_user_error_naming_it(tmp_path):
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"not a png at all")
    with pytest.raises(VrrInputError, match="broken.png"):
        vio.read_image(bad)
    with pytest.raises(VrrInputError, match="missing.exr"):
        vio.read_image(tmp_path / "missing.exr")


def test_pfm_is_read_right_way_up(tmp_path):
    # PFM stores rows bottom to top; write one by hand so the test does not trust the writer.
    image = np.arange(12, dtype=np.float32).reshape(3, 4)
    with open(tmp_path / "d.pfm", "wb") as f:
        f.write(b"Pf\n4 3\n-1.0\n")
        f.write(image[::-1].astype("<f4").tobytes())
    pixels, names, meta = vio.read_image(tmp_path / "d.pfm")
    assert meta["encoding"] == "linear"
    np.testing.assert_array_equal(pixels[..., 0], image)


def test_one_pixel_images(tmp_path):
    for name in ("one.png", "one.exr", "one.tif", "one.jpg"):
        vio.write_image(tmp_path / name, np.full((1, 1, 3), 0.5, dtype=np.float32))
        pixels, _, _ = vio.read_image(tmp_path / name)
        assert pixels.shape == (1, 1, 3)
    vio.write_exr_rgbz(tmp_path / "s.exr", np.ones((1, 1)), np.ones((1, 1)))
    pixels, names, _ = vio.read_image(tmp_path / "s.exr")
    assert names == ["Y", "Z"] and pixels.shape == (1, 1, 2)


def test_integer_counts_of_16bit_png(tmp_path):
    # write_image writes 8-bit PNG; a 16-bit map (as depth cameras save) comes from OIIO itself.
    spec = oiio.ImageSpec(4, 1, 1, "uint16")
    out = oiio.ImageOutput.create(str(tmp_path / "d16.png"))
    assert out.open(str(tmp_path / "d16.png"), spec)
    assert out.write_image(np.array([[[0], [1], [1000], [65535]]], dtype=np.uint16))
    out.close()
    raw, _, meta = vio.read_image(tmp_path / "d16.png", integer_counts=True)
    assert meta["pixel_type"] == "uint16"
    np.testing.assert_array_equal(raw[0, :, 0], [0, 1, 1000, 65535])
    scaled, _, _ = vio.read_image(tmp_path / "d16.png")
    np.testing.assert_allclose(scaled[0, :, 0], [0, 1 / 65535, 1000 / 65535, 1], rtol=1e-6, atol=0)


@pytest.mark.parametrize("suffix", [".exr", ".png"])
def test_an_unaligned_array_is_written(tmp_path, suffix):
    # what a Dask worker's image looks like after deserialisation: float32 at an odd address
    # inside a byte buffer (vrr cohort wrote none of its EXRs before this was handled)
    want = np.random.default_rng(0).uniform(0, 1, (20, 28, 3)).astype(np.float32)
    raw = np.zeros(want.nbytes + 1, np.uint8)
    raw[1:] = want.view(np.uint8).ravel()
    unaligned = raw[1:].view(np.float32).reshape(want.shape)
    assert not unaligned.flags.aligned
    vio.write_image(tmp_path / f"a{suffix}", unaligned)
    got, _, _ = vio.read_image(tmp_path / f"a{suffix}")
    if suffix == ".png":  # stored as sRGB levels, read back as they are stored
        want = color.encode(want, "srgb")
    np.testing.assert_allclose(got, want, rtol=0, atol=0 if suffix == ".exr" else 0.5 / 255 + 1e-6)


def test_write_image_keeps_infinite_depth_in_a_z_channel_and_refuses_integer_counts(tmp_path):
    """+inf in an EXR's Z channel is a point infinitely far (a scene's sky): written and read
    back; NaN there, or inf in colour, is still refused. Integer counts are not linear light:
    uint8 200 would be written as 200× white, so they are refused with the fix."""
    import numpy as np

    from vrr.errors import VrrInputError
    from vrr.scenes.io import read_image, write_image

    px = np.full((4, 5, 4), 0.25, np.float32)
    px[0, 0, 3] = np.inf
    out = write_image(tmp_path / "rgbz.exr", px, channel_names=["R", "G", "B", "Z"])
    back, names, _ = read_image(out)
    assert names == ["R", "G", "B", "Z"] and np.isinf(back[0, 0, 3]) and back[1, 1, 3] == 0.25
    px[0, 0, 0] = np.inf
    with pytest.raises(RuntimeError, match="infinite"):
        write_image(tmp_path / "bad.exr", px, channel_names=["R", "G", "B", "Z"])
    px[0, 0, 0], px[0, 1, 3] = 0.25, np.nan
    with pytest.raises(RuntimeError, match="NaN"):
        write_image(tmp_path / "bad.exr", px, channel_names=["R", "G", "B", "Z"])
    with pytest.raises(VrrInputError, match="floating point; got uint8 .* / 255"):
        write_image(tmp_path / "counts.png", np.full((3, 3, 3), 200, np.uint8))
    assert not (tmp_path / "bad.exr").exists() and not (tmp_path / "counts.png").exists()
