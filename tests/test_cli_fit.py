"""The `vrr fit` command-line contract: JSON keys, exit codes, warnings, --out round trip."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vrr.cli.main import main
from vrr.wavefront.coefficients import read_coefficients
from vrr.wavefront.fit import fit
from vrr.wavefront.measurements import read_measurement
from vrr.wavefront.zernike import n_modes, wavefront

ROOT = Path(__file__).resolve().parent.parent
EXPORTS = ROOT / "wavefronts" / "exports"
SLOPES = EXPORTS / "indiana_60_OD_r00_slopes.csv"
SPOTS = EXPORTS / "case_keratoconus_like_spots.csv"
MAP = EXPORTS / "indiana_60_OD_r00_map.csv"
KEYS = {"coefficients_um", "pupil_mm", "residual_rms_um", "max_order", "condition_number"}


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _slope_file(tmp_path, x, y, c, *, centre=(0.0, 0.0), name="scan.csv", extra=()):
    r = 3.0
    _, dx, dy = wavefront(c, (x - centre[0]) / r, (y - centre[1]) / r, derivatives=True)
    lines = ["# pupil_diameter_mm: 6", "# wavelength_nm: 550", *extra,
             "x_mm,y_mm,dwdx_mrad,dwdy_mrad"]
    lines += [",".join(repr(float(v)) for v in row)
              for row in np.column_stack([x, y, dx / r, dy / r])]
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def _grid(pitch, centre=(0.0, 0.0)):
    k = np.arange(-20, 20) + 0.5
    X, Y = np.meshgrid(k * pitch, k * pitch)
    inside = np.hypot(np.abs(X - centre[0]) + pitch / 2, np.abs(Y - centre[1]) + pitch / 2) <= 3
    return X[inside], Y[inside]


# --- the JSON contract ---------------------------------------------------------------------------


@pytest.mark.parametrize("path", [SLOPES, SPOTS, MAP], ids=["slopes", "spots", "map"])
def test_json_has_the_contract_keys_and_matches_the_api(capsys, path):
    code, out, err = run(capsys, "fit", path, "--json")
    assert code == 0, err
    assert err == ""
    s = json.loads(out)
    assert set(s) >= KEYS
    assert len(s["coefficients_um"]) == n_modes(6) and s["max_order"] == 6
    assert s["pupil_mm"] == 6.0
    assert 1.0 <= s["condition_number"] < 2.0
    api = fit(read_measurement(path))
    np.testing.assert_array_equal(s["coefficients_um"], api.coefficients_um)
    assert s["residual_rms_um"] == api.residual_rms
    kind = "map" if path == MAP else "slopes"
    assert s["kind"] == kind and s["residual_rms_unit"] == ("um" if kind == "map" else "mrad")
    if kind == "slopes":
        assert s["coefficients_um"][0] == 0.0
    # tilt is data: reported, not dropped
    truth = read_coefficients(ROOT / "wavefronts" / path.name.replace(
        "_" + path.stem.rsplit("_", 1)[1], "")).coefficients_um
    assert s["coefficients_um"][1] == pytest.approx(truth[1], abs=0.06)


def test_options_reach_the_fit(capsys):
    code, out, err = run(capsys, "fit", SLOPES, "--max-order", "4", "--robust", "--json",
                         "--wavelength-nm", "600", "--kind", "slopes")
    assert code == 0, err
    s = json.loads(out)
    assert s["max_order"] == 4 and len(s["coefficients_um"]) == 15
    assert s["robust_scale"] > 0 and s["wavelength_nm"] == 600
    code, out, _ = run(capsys, "fit", MAP, "--pupil-mm", "4", "--json")
    s = json.loads(out)
    assert code == 0 and s["pupil_mm"] == 4 and s["n_used"] < s["n_values"]


def test_text_output_lists_every_coefficient(capsys):
    code, out, err = run(capsys, "fit", SPOTS, "--max-order", "3")
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("fit") and "case_keratoconus_like_spots.csv" in lines[0]
    assert "mrad" in out and "condition" in out
    assert sum(1 for line in lines if line.strip()[:1].isdigit()) == n_modes(3)


# --- --out ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".csv", ".json"])
def test_out_round_trip_into_vrr_eye(tmp_path, capsys, suffix):
    eye = tmp_path / f"fitted{suffix}"
    code, out, err = run(capsys, "fit", SLOPES, "--out", eye, "--json")
    assert code == 0, err
    s = json.loads(out)
    assert s["out"] == str(eye)
    rec = read_coefficients(eye)
    np.testing.assert_array_equal(rec.coefficients_um, s["coefficients_um"])
    assert rec.pupil_mm == 6.0 and rec.wavelength_nm == 550.0 and rec.side == "OD"
    assert "vrr fit" in rec.meta["provenance"]
    assert "make_exports.py" in rec.meta["measurement_provenance"]
    code, out, err = run(capsys, "eye", eye, "--pupil-mm", "3", "--json")
    assert code == 0, err
    summary = json.loads(out)
    assert summary["measured_pupil_mm"] == 6.0 and summary["pupil_mm"] == 3.0


def test_out_is_never_overwritten_without_force_nor_the_input_ever(tmp_path, capsys):
    eye = tmp_path / "eye.csv"
    eye.write_text("precious")
    code, _, err = run(capsys, "fit", SLOPES, "--out", eye)
    assert code == 2 and "--force" in err and err.count("\n") == 1
    assert eye.read_text() == "precious"
    assert run(capsys, "fit", SLOPES, "--out", eye, "--force")[0] == 0
    assert read_coefficients(eye).coefficients_um.size == 28
    scan = tmp_path / "scan.csv"
    scan.write_text(SLOPES.read_text())
    code, _, err = run(capsys, "fit", scan, "--out", scan, "--force")
    assert code == 2 and "input" in err
    assert scan.read_text() == SLOPES.read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["eye.csv", "scan.csv"]


def test_out_needs_a_wavelength(tmp_path, capsys):
    grid = np.full((9, 9), np.nan)
    g = np.arange(9) - 4
    X, Y = np.meshgrid(g, -g)
    inside = np.hypot(X, Y) <= 4.5
    grid[inside] = 0.01 * X[inside]
    path = tmp_path / "map.npy"
    np.save(path, grid)
    code, _, err = run(capsys, "fit", path, "--pupil-mm", "6", "--max-order", "2",
                       "--out", tmp_path / "eye.csv")
    assert code == 2 and "--wavelength-nm" in err
    assert not (tmp_path / "eye.csv").exists()
    code, _, err = run(capsys, "fit", path, "--pupil-mm", "6", "--max-order", "2",
                       "--wavelength-nm", "633", "--out", tmp_path / "eye.csv")
    assert code == 0, err
    rec = read_coefficients(tmp_path / "eye.csv")
    assert rec.wavelength_nm == 633
    r = np.sqrt(inside.sum() / np.pi)
    assert rec.coefficients_um[2] == pytest.approx(0.01 * r / 2)  # x tilt: +x to the right


# --- rank deficiency, centre, outliers ---------------------------------------------------------


def test_unsupported_order_is_lowered_with_one_warning_line(tmp_path, capsys):
    x, y = _grid(1.0)  # 16 lenslets over 6 mm
    c = np.random.default_rng(3).normal(0, 0.2, n_modes(4))
    path = _slope_file(tmp_path, x, y, c)
    code, out, err = run(capsys, "fit", path, "--json")
    assert code == 0
    assert err.startswith("vrr: warning: ") and err.count("\n") == 1
    assert "order 4" in err and str(path) in err
    s = json.loads(out)
    assert s["max_order"] == 4 and len(s["coefficients_um"]) == n_modes(4)
    assert s["requested_max_order"] == 6 and len(s["warnings"]) == 1
    np.testing.assert_allclose(s["coefficients_um"][1:], c[1:], rtol=0, atol=1e-9)
    code, out, err = run(capsys, "fit", path, "--strict")
    assert code == 2 and out == ""
    assert err.startswith("vrr: error: ") and err.count("\n") == 1
    assert "--max-order 4" in err


def test_near_collinear_lenslets_are_lowered_or_refused(tmp_path, capsys):
    rng = np.random.default_rng(7)
    x = np.arange(-2.8, 2.81, 0.4)
    y = rng.normal(0.0, 0.05, x.size)  # 0.05 mm off a line
    c = rng.normal(0, 0.2, n_modes(4))
    c[0] = 0
    path = _slope_file(tmp_path, x, y, c)
    code, out, err = run(capsys, "fit", path, "--json")
    assert code == 0 and err.count("\n") == 1
    assert "order 1 at most, not 6" in err and "near a line" in err
    assert json.loads(out)["max_order"] == 1
    code, out, err = run(capsys, "fit", path, "--strict")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "near a line" in err and "--max-order 1" in err
    # nor do they locate the pupil (the centre came out at -208 195 mm)
    code, out, err = run(capsys, "fit", path, "--fit-centre", "--max-order", "1")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "cannot find the pupil centre" in err and "near a line" in err


def test_fit_centre_finds_a_decentred_pupil(tmp_path, capsys):
    centre = (0.5, -0.4)
    x, y = _grid(0.4, centre)
    c = np.random.default_rng(4).normal(0, 0.2, n_modes(5))
    c[0] = 0
    path = _slope_file(tmp_path, x, y, c, centre=centre, extra=["# lenslet_pitch_mm: 0.4"])
    code, out, err = run(capsys, "fit", path, "--max-order", "5", "--fit-centre", "--json")
    assert code == 0 and err == ""
    s = json.loads(out)
    assert np.hypot(*np.subtract(s["centre_offset_mm"], centre)) < 0.4 / 6
    assert s["residual_rms_um"] < 1e-12
    code, out, err = run(capsys, "fit", path, "--max-order", "5", "--json")
    assert code == 0 and "--fit-centre" in err  # lenslets fall outside the assumed pupil
    assert json.loads(out)["centre_offset_mm"] == [0.0, 0.0]


def test_robust_handles_outliers(tmp_path, capsys):
    x, y = _grid(0.4)
    c = np.random.default_rng(5).normal(0, 0.2, n_modes(6))
    c[0] = 0
    r = 3.0
    _, dx, dy = wavefront(c, x / r, y / r, derivatives=True)
    rng = np.random.default_rng(6)
    v = np.column_stack([dx, dy]) / r + rng.normal(0, 0.02, (x.size, 2))
    bad = rng.choice(x.size, 8, replace=False)
    v[bad] += rng.choice([-2.0, 2.0], (8, 2))
    path = tmp_path / "outliers.csv"
    path.write_text("# pupil_diameter_mm: 6\n# wavelength_nm: 550\nx_mm,y_mm,dwdx_mrad,dwdy_mrad\n"
                    + "".join(f"{a!r},{b!r},{p!r},{q!r}\n"
                              for a, b, p, q in np.column_stack([x, y, v]).tolist()))
    plain = json.loads(run(capsys, "fit", path, "--json")[1])
    robust = json.loads(run(capsys, "fit", path, "--robust", "--json")[1])
    err_plain = np.abs(np.subtract(plain["coefficients_um"], c)).max()
    err_robust = np.abs(np.subtract(robust["coefficients_um"], c)).max()
    assert err_robust < 0.02 < err_plain
    assert robust["robust_scale"] == pytest.approx(0.02, rel=0.25)


def test_lenslet_average_needs_slopes_with_a_pitch(capsys):
    code, out, err = run(capsys, "fit", SPOTS, "--lenslet-average", "--max-order", "7", "--json")
    assert code == 0, err
    truth = read_coefficients(ROOT / "wavefronts" / "case_keratoconus_like.csv").coefficients_um
    assert json.loads(out)["coefficients_um"][1] == pytest.approx(truth[1], abs=0.01)
    code, _, err = run(capsys, "fit", MAP, "--lenslet-average")
    assert code == 2 and "slopes" in err


def test_zemax_listing_is_converted(tmp_path, capsys):
    path = tmp_path / "zemax.txt"
    path.write_text("Listing of Zernike Standard Coefficient Data\n\nWavelength : 0.6 µm\n\n"
                    "Z  1  0.5 : 1\nZ  4  -0.25 : 3^(1/2) (2p^2 - 1)\nZ 22 0.1 : x\n")
    code, out, err = run(capsys, "fit", path, "--pupil-mm", "5", "--max-order", "4", "--json")
    assert code == 0, err
    s = json.loads(out)
    assert s["kind"] == "listing" and s["max_order"] == 4 and s["pupil_mm"] == 5
    assert s["coefficients_um"][0] == pytest.approx(0.3)
    assert s["coefficients_um"][4] == pytest.approx(-0.15)
    assert s["residual_rms_um"] == pytest.approx(0.06)  # Noll 22 = (6, 0): dropped at order 4
    code, _, err = run(capsys, "fit", path, "--max-order", "4")
    assert code == 2 and "--pupil-mm" in err


# --- user errors: one line, exit 2 -------------------------------------------------------------

BAD = [
    ("empty.csv", "", "empty"),
    ("prose.csv", "Dear doctor,\nplease find the scan attached.\n", "no numbers"),
    ("binary.csv", b"\x89PNG\r\n\x1a\n\x00\x00", "binary"),
    ("nan.csv", "nan,nan\nnan,nan\n", "NaN"),
    ("word.csv", "1,2\n3,x\n", "line 2"),
    ("column.csv", "# pupil_diameter_mm: 6\n# wavelength_nm: 550\nx_mm,y_mm,dwdx_mrad\n0,0,0\n",
     "missing column"),
    ("units.csv", "# pupil_diameter_mm: 6\n# wavelength_nm: 550\nx_mm,y_mm,dx_px,dy_px\n0,0,0,0\n",
     "unknown units"),
]


@pytest.mark.parametrize(("name", "content", "needle"), BAD, ids=[b[0] for b in BAD])
def test_malformed_files_exit_2_with_one_line(tmp_path, capsys, name, content, needle):
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    code, out, err = run(capsys, "fit", path, "--pupil-mm", "6")
    assert code == 2 and out == ""
    assert err.startswith("vrr: error: ") and err.count("\n") == 1
    assert str(path) in err and needle in err and "Traceback" not in err


@pytest.mark.parametrize(("argv", "needle"), [
    (["--max-order", "0"], "--max-order"),
    (["--max-order", "six"], "--max-order"),
    (["--max-order", "25"], "--max-order"),
    (["--pupil-mm", "-6"], "--pupil-mm"),
    (["--pupil-mm", "7"], "--pupil-mm 7"),
    (["--sample-mm", "0.1"], "--sample-mm"),
    (["--kind", "spots"], "--kind"),
    (["--kind", "map"], "slope table"),
    (["--force"], "--force"),
    (["--out", "eye.png"], ".csv or .json"),
    (["--wavelength-nm", "nan"], "--wavelength-nm"),
])
def test_bad_options_exit_2_with_one_line(tmp_path, capsys, monkeypatch, argv, needle):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "fit", SLOPES, *argv)
    assert code == 2 and out == ""
    assert err.startswith("vrr: error: ") and err.count("\n") == 1 and needle in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("eye", ["case_myope_-3D.csv", "isetbio_eye0.csv", "bare", "json"])
def test_a_coefficient_file_is_refused_not_fitted_as_a_map(tmp_path, capsys, eye):
    # case_myope_-3D.csv was read as a 36 × 2 map and "fitted": exit 0, piston 8.8 µm
    if eye == "bare":
        path = tmp_path / "eye.txt"
        path.write_text("0\n0\n0\n-0.12\n0.85\n0.03\n")
    elif eye == "json":
        path = tmp_path / "eye.json"
        path.write_text(json.dumps({"pupil_mm": 6, "coefficients": [0, 0, 0, 0.1, 0.3]}))
    else:
        path = ROOT / "wavefronts" / eye
    code, out, err = run(capsys, "fit", path)
    assert code == 2 and out == ""
    assert err.startswith("vrr: error: ") and err.count("\n") == 1
    assert str(path) in err and "coefficient file" in err and "vrr eye" in err


@pytest.mark.parametrize("kind", ["map", "slopes"])
def test_absurd_values_exit_2_with_one_line_not_an_empty_nlopt_error(tmp_path, capsys, kind):
    if kind == "map":
        grid = np.full((9, 9), np.nan)
        g = np.arange(9) - 4
        X, Y = np.meshgrid(g, -g)
        inside = np.hypot(X, Y) <= 4.5
        grid[inside] = 0.01 * X[inside]
        grid[4, 4] = 1e300
        path = tmp_path / "map.csv"
        np.savetxt(path, grid, delimiter=",")
        needle = "line 5, column 5"
    else:
        x, y = _grid(0.4)
        path = _slope_file(tmp_path, x, y, np.array([0, 0.1, 0.2, 0.0, 0.3]))
        lines = path.read_text().splitlines()
        lines[5] = lines[5].rsplit(",", 1)[0] + ",1e300"
        path.write_text("\n".join(lines) + "\n")
        needle = "line 6: dwdy_mrad = 1e+300"
    code, out, err = run(capsys, "fit", path, "--pupil-mm", "6")
    assert code == 2 and out == "", err
    assert err.startswith("vrr: error: ") and err.count("\n") == 1
    assert needle in err and str(path) in err


def test_map_without_a_scale_names_the_options(tmp_path, capsys):
    path = tmp_path / "bare.csv"
    path.write_text("nan,1,nan\n1,1,1\nnan,1,nan\n")
    code, _, err = run(capsys, "fit", path)
    assert code == 2 and "--pupil-mm" in err and "--sample-mm" in err


def test_console_script_exits_2_without_traceback(tmp_path):
    res = subprocess.run([sys.executable, "-m", "vrr.cli", "fit", str(tmp_path / "none.csv")],
                         capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr and res.stderr.count("\n") == 1
    assert "no such file" in res.stderr


@pytest.mark.parametrize("table", ["sampleZernikeCoeffs.tsv", "indiana_60_OD_sample.csv"])
def test_a_multi_eye_coefficient_table_is_not_fitted_as_a_map(capsys, table):
    # a NaN-free table (rows = j, one column per eye) parsed as a 65 × 9 "map" and exited 0
    code, out, err = run(capsys, "fit", ROOT / "wavefronts" / table, "--pupil-mm", "6")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "not a round pupil" in err and "vrr eye" in err and "--kind map" in err
    # forced, the reader does as it is told
    code, out, err = run(capsys, "fit", ROOT / "wavefronts" / table, "--pupil-mm", "6",
                         "--kind", "map", "--max-order", "2", "--json")
    assert code == 0, err
