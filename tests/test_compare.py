"""Comparison helpers and the `vrr compare` command."""

import numpy as np
import pytest

from vrr.cli import main
from vrr.compare import compare, edge_band, errors
from vrr.layers import bar, layered_scene, plane
from vrr.optics import ThinLens


def test_edge_band_marks_depth_edges_only():
    depth = np.ones((10, 12))
    depth[:, 6:] = 3.0  # 1 D → 0.33 D
    band = edge_band(depth, width_px=1)
    assert band[:, 4:8].all() and not band[:, :4].any() and not band[:, 9:].any()
    smooth = 1.0 / np.linspace(2.0, 1.5, 12)[None, :] * np.ones((10, 1))
    assert not edge_band(smooth).any()


def test_errors():
    a = np.zeros((4, 4, 3))
    b = np.full((4, 4, 3), 0.1)
    e = errors(b, a, band=np.eye(4, dtype=bool))
    assert e["rms"] == pytest.approx(0.1) and e["max"] == pytest.approx(0.1)
    assert e["psnr_db"] == pytest.approx(20.0) and e["band_rms"] == pytest.approx(0.1)
    assert errors(a, a)["psnr_db"] == float("inf")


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
