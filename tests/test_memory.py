"""Memory: decode and encode in bands give the whole-frame answer; a scene that cannot be held
within --max-memory-gb is refused from its header, before its pixels are read."""

import numpy as np

from vrr import color
from vrr.cli.main import main
from vrr.scenes import io as vio


def test_banded_encoding_is_the_whole_frame_formula(tmp_path, monkeypatch):
    rng = np.random.default_rng(5)
    linear = rng.uniform(-0.05, 1.1, (37, 23, 3)).astype(np.float32)
    monkeypatch.setattr(vio, "BAND_VALUES", 100)  # many bands, one a partial one
    out = vio.write_image(tmp_path / "a.tif", linear)
    counts, _, _ = vio.read_image(out, integer_counts=True)
    whole = np.rint(np.clip(color.encode(linear, "srgb"), 0, 1) * 65535)
    np.testing.assert_array_equal(counts, whole)


def test_decoding_in_place_is_decoding_a_copy():
    rng = np.random.default_rng(6)
    encoded = rng.uniform(0, 1, (9, 11, 3)).astype(np.float32)
    copied = color.decode(encoded, "srgb")
    own = encoded.copy()
    back = color.decode(own, "srgb", in_place=True)
    assert back is own  # no second frame
    np.testing.assert_array_equal(back, copied)
    # anything that cannot be decoded in place is copied, the input untouched
    f64 = encoded.astype(np.float64)
    np.testing.assert_array_equal(color.decode(f64, "srgb", in_place=True), copied)
    np.testing.assert_array_equal(f64, encoded.astype(np.float64))


def test_a_scene_beyond_the_budget_is_refused_before_loading(tmp_path, capsys):
    rgb, depth = tmp_path / "rgb.png", tmp_path / "d.npy"
    vio.write_image(rgb, np.full((100, 120, 3), 0.5, np.float32))
    np.save(depth, np.ones((100, 120), np.float32))
    code = main(["simulate", "--scene", str(rgb), "--depth", str(depth), "--fov-deg", "10",
                 "--pupil-mm", "3", "--accommodation-d", "1", "--max-memory-gb", "0.0002",
                 "--out", str(tmp_path / "o.png")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "--max-memory-gb" in err and "120×100" in err and "loading" in err
    assert not (tmp_path / "o.png").exists()
