"""Comparison helpers and the `vrr compare` command."""

import sys
import types
from unittest.mock import MagicMock

import numpy as np
import pytest

from vrr.cli.main import main
from vrr.errors import VrrInputError
from vrr.methods.compare import (
    Comparison,
    compare,
    edge_band,
    errors,
    figure,
    vergence_edge_band,
)
from vrr.optics.camera import ThinLens
from vrr.scenes.layers import bar, layered_scene, plane, tilted_plane


def test_edge_band_marks_depth_edges_only():
    depth = np.ones((10, 12))
    depth[:, 6:] = 3.0  # 1 D → 0.33 D
    band = edge_band(depth, width_px=1)
    assert band[:, 4:8].all() and not band[:, :4].any() and not band[:, 8:].any()
    smooth = 1.0 / np.linspace(2.0, 1.5, 12)[None, :] * np.ones((10, 1))
    assert not edge_band(smooth).any()


def test_edge_band_of_a_step_is_2_width_plus_2_columns():
    # A vertical step between columns 9 and 10: both are edge pixels, and every pixel of a row
    # is nearest to the edge pixel in its own row, so the band is columns 9 − w … 10 + w.
    depth = np.full((8, 30), 2.0)
    depth[:, 10:] = 0.5  # 0.5 D → 2 D
    for width, first, last in ((0, 9, 10), (2, 7, 12), (2.9, 7, 12), (3, 6, 13)):
        band = edge_band(depth, width_px=width)
        columns = np.flatnonzero(band.all(axis=0))
        assert band.any(axis=0).sum() == columns.size == 2 * int(width) + 2
        assert (columns[0], columns[-1]) == (first, last)


def test_edge_band_is_a_euclidean_disc_around_4_neighbour_edges():
    # One pixel nearer than its surround: it and its 4 neighbours (not the diagonals) are edge
    # pixels. Around them a band of 3 px reaches (3, 2) from the centre (√8 from (1, 0)), which
    # 3 dilations (a diamond, |x| + |y| ≤ 4) would not, and not (3, 3) (√13 > 3).
    v = np.zeros((21, 21))
    v[10, 10] = 1.0
    assert np.array_equal(np.argwhere(vergence_edge_band(v, width_px=0)),
                          [[9, 10], [10, 9], [10, 10], [10, 11], [11, 10]])
    band = vergence_edge_band(v, width_px=3)
    assert band[10 + 3, 10 + 2] and band[10 - 2, 10 + 3] and band[10 + 4, 10]
    assert not band[10 + 3, 10 + 3] and not band[10 + 5, 10]


def test_edge_band_jump_must_exceed_jump_d():
    v = np.zeros((6, 6))
    v[:, 3:] = 0.5  # exact in binary: the jump is 0.5 D, no rounding
    assert not vergence_edge_band(v, jump_d=0.5).any()
    assert vergence_edge_band(v, jump_d=0.25).any()
    # a defocus map A − 1/z has the same jumps as the vergence 1/z: the same band
    assert np.array_equal(vergence_edge_band(2.0 - v, jump_d=0.25),
                          vergence_edge_band(v, jump_d=0.25))
    assert not vergence_edge_band(np.full((5, 7), 1.5), jump_d=0).any()  # uniform: no band


def test_edge_band_takes_infinite_depth():
    depth = np.full((6, 8), np.inf)
    depth[:, :4] = 1.0  # 1 D against 0 D
    band = edge_band(depth, width_px=1, jump_d=0.99)
    assert np.array_equal(band.all(axis=0), [0, 0, 1, 1, 1, 1, 0, 0])
    assert not edge_band(depth, jump_d=1.0).any()
    assert not edge_band(np.full((4, 4), np.inf)).any()


@pytest.mark.parametrize("call, name", [
    (lambda: edge_band(np.ones((4, 4)), width_px=-1), "width_px"),
    (lambda: edge_band(np.ones((4, 4)), width_px=np.nan), "width_px"),
    (lambda: edge_band(np.ones((4, 4)), jump_d=-0.1), "jump_d"),
    (lambda: edge_band(np.ones((4, 4)), jump_d=np.inf), "jump_d"),
    (lambda: edge_band(np.ones((4, 4, 3))), "depth_m"),
    (lambda: edge_band(np.zeros((4, 4))), "depth_m"),
    (lambda: vergence_edge_band(np.ones(4)), "vergence_d"),
    (lambda: vergence_edge_band(np.full((4, 4), np.nan)), "vergence_d"),
])
def test_edge_band_rejects_impossible_parameters(call, name):
    with pytest.raises(VrrInputError, match=name):
        call()


def test_errors():
    a = np.zeros((4, 4, 3))
    b = np.full((4, 4, 3), 0.1)
    e = errors(b, a, band=np.eye(4, dtype=bool))
    assert e["rms"] == pytest.approx(0.1) and e["max"] == pytest.approx(0.1)
    assert e["psnr_db"] == pytest.approx(20.0) and e["band_rms"] == pytest.approx(0.1)
    assert errors(a, a)["psnr_db"] == float("inf")


def test_without_depth_edges_the_edge_band_error_is_none_and_printed_as_a_dash(tmp_path):
    a = np.zeros((4, 4, 3))
    b = np.full((4, 4, 3), 0.1)
    assert errors(b, a)["band_rms"] is None  # no band given
    assert errors(b, a, band=np.zeros((4, 4), bool))["band_rms"] is None  # an empty band
    # A tilted plane, 1 m to 2 m over 32 columns: 0.016 D between neighbours, no depth edge.
    rgb = np.random.default_rng(1).uniform(0.2, 0.9, (32, 32, 3)).astype(np.float32)
    scene = layered_scene([tilted_plane(rgb, depth_first_m=1.0, depth_last_m=2.0)], fov_deg=4.0)
    r = compare(scene, ThinLens(4.0, 1.5), methods=("rokita",), n_pupil=16)
    assert not r.band.any() and r.errors["rokita"]["band_rms"] is None
    assert r.errors["rokita"]["rms"] > 0
    row = r.table().splitlines()[1]
    assert row.startswith("rokita") and row.endswith("— (no edges)") and "nan" not in row
    pytest.importorskip("matplotlib.pyplot")
    figure(r, tmp_path / "fig.png")  # the panel titles take the missing band too
    assert (tmp_path / "fig.png").stat().st_size > 0


def test_compare_on_the_survey_figure_4_scene():
    n = 48
    rgb = np.random.default_rng(0).uniform(0.2, 0.9, (n, n, 3)).astype(np.float32)
    scene = layered_scene([bar((n, n), depth_m=0.5, columns=(21, 27), colour=(0, 0, 0)),
                           plane(rgb, depth_m=2.0)], fov_deg=8.0)
    r = compare(scene, ThinLens(8.0, 0.5), methods=("slices", "potmesil"), n_pupil=64)
    assert set(r.images) == {"slices", "potmesil"} and r.reference is not None
    assert r.errors["slices"]["band_rms"] < r.errors["potmesil"]["band_rms"]
    assert "potmesil" in r.table()


def test_cli_compare_writes_a_figure(tmp_path, capsys):
    out = tmp_path / "fig.png"
    code = main(["compare", "--scene", "demo:motorcycle", "--optics", "thinlens",
                 "--aperture-mm", "6", "--focus-m", "2.5", "--methods", "slices,rokita",
                 "--no-reference", "--out", str(out)])
    text, err = capsys.readouterr()
    assert code == 0, err
    assert out.stat().st_size > 10_000 and "rokita" in text
    code = main(["compare", "--scene", "demo:motorcycle", "--optics", "thinlens",
                 "--aperture-mm", "6", "--focus-m", "2.5", "--methods", "slices,magic",
                 "--out", str(tmp_path / "x.png")])
    assert code == 2 and "--methods" in capsys.readouterr()[1]


def _tiny_comparison():
    r = Comparison()
    r.images["slices"] = np.full((4, 4, 3), 0.5, np.float32)
    r.seconds["slices"] = 0.1
    return r


def _stand_in_without_pyplot():
    m = types.ModuleType("matplotlib")  # a module, even versioned, but no pyplot below it
    m.__version__ = "3.9.0"
    m.use = lambda *args, **kwargs: None
    return m


@pytest.mark.parametrize("hidden", ["absent", "stand-in module", "colour-science mock"])
def test_a_figure_without_a_real_matplotlib_says_how_to_install_it(hidden, monkeypatch, tmp_path):
    # absent: None in sys.modules makes `import matplotlib` raise ImportError. colour-science,
    # when matplotlib is missing, puts MagicMocks there instead, which import without error; a
    # figure drawn with them died later in "not enough values to unpack".
    if hidden == "absent":
        main_module, pyplot_module = None, None
    elif hidden == "stand-in module":
        main_module, pyplot_module = _stand_in_without_pyplot(), None
    else:
        main_module, pyplot_module = MagicMock(), MagicMock()
    monkeypatch.setitem(sys.modules, "matplotlib", main_module)
    if pyplot_module is None and hidden != "absent":
        monkeypatch.delitem(sys.modules, "matplotlib.pyplot", raising=False)
    else:
        monkeypatch.setitem(sys.modules, "matplotlib.pyplot", pyplot_module)
    out = tmp_path / "fig.png"
    with pytest.raises(VrrInputError) as info:
        figure(_tiny_comparison(), out)
    assert str(info.value) == 'figures need matplotlib: pip install "vrr[figures]"'
    assert not out.exists()


def test_a_figure_with_matplotlib_is_a_png(tmp_path):
    pytest.importorskip("matplotlib.pyplot")
    out = tmp_path / "fig.png"
    figure(_tiny_comparison(), out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_vrr_compare_without_matplotlib_says_so_before_rendering(monkeypatch, tmp_path, capsys):
    from vrr.cli import main

    monkeypatch.setitem(sys.modules, "matplotlib", MagicMock())  # colour-science's stand-in
    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", MagicMock())
    rendered = []
    monkeypatch.setattr("vrr.methods.compare.compare", lambda *a, **k: rendered.append(1))
    code = main(["compare", "--scene", "demo:motorcycle", "--optics", "thinlens",
                 "--aperture-mm", "8", "--focus-m", "2.5", "--out", str(tmp_path / "c.png")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and 'pip install "vrr[figures]"' in err
    assert not rendered
