"""Measurement readers: wavefront maps, slope and spot tables, Zemax listings, every bad file."""

import os
from pathlib import Path

import numpy as np
import pytest
from conftest import without_blocking

from vrr.errors import VrrInputError
from vrr.wavefront.coefficients import read_zemax_zernike
from vrr.wavefront.measurements import (
    Measurement,
    detect_kind,
    map_to_measurement,
    read_map,
    read_measurement,
    read_slopes,
)

EXPORTS = Path(__file__).resolve().parent.parent / "wavefronts" / "exports"
BUNDLED = EXPORTS.parent

SLOPES = """# pupil_diameter_mm: 6
# wavelength_nm: 840
# eye: OS
# lenslet_pitch_mm: 0.5
# provenance: typed in for a test
x_mm,y_mm,dwdx_mrad,dwdy_mrad
-0.5,0.0,0.1,-0.2
0.5,0.0,0.3,0.4
0.0,0.5,-0.1,0.0
"""


def _file(tmp_path, name, content):
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    return path


def _error(call, path, *args, **kw):
    """The one-line message for ``path``; it always names the file."""
    with pytest.raises(VrrInputError) as info:
        call(path, *args, **kw)
    message = str(info.value)
    assert "\n" not in message and "Traceback" not in message
    assert str(path) in message
    return message


def _disc_map(n=21, value=None):
    """n × n grid, NaN outside the inscribed disc (sample centres within n/2 of the middle)."""
    g = np.arange(n) - (n - 1) / 2
    X, Y = np.meshgrid(g, -g)  # row 0 = +y, column 0 = −x
    W = (X if value is None else value(X, Y)).astype(float)
    W[np.hypot(X, Y) > n / 2] = np.nan
    return W


# --- wavefront maps -------------------------------------------------------------------------


def test_map_orientation_row0_is_plus_y_column0_is_minus_x():
    grid = np.full((3, 3), np.nan)
    grid[0, 0] = 1.0  # top left: −x, +y
    grid[2, 2] = 2.0  # bottom right: +x, −y
    grid[1, 1] = 0.0
    m = map_to_measurement(grid, sample_mm=0.5)
    by_value = dict(zip(m.values.tolist(), zip(m.x_mm.tolist(), m.y_mm.tolist(), strict=True),
                        strict=True))
    assert by_value[1.0] == pytest.approx((-0.5, 0.5))
    assert by_value[2.0] == pytest.approx((0.5, -0.5))
    assert by_value[0.0] == pytest.approx((0.0, 0.0))


def test_map_centre_is_centroid_and_radius_spans_the_pupil():
    W = _disc_map(21)
    padded = np.full((30, 34), np.nan)
    padded[3:24, 9:30] = W  # off the array centre: the centroid, not the array middle, is used
    m = map_to_measurement(padded, pupil_mm=6.0)
    count = np.isfinite(W).sum()
    radius = np.sqrt(count / np.pi)
    assert m.spacing_mm == pytest.approx(3.0 / radius)
    assert m.pupil_mm == 6.0
    assert np.mean(m.x_mm) == pytest.approx(0.0, abs=1e-12)
    assert np.mean(m.y_mm) == pytest.approx(0.0, abs=1e-12)
    assert m.n_points == count and m.kind == "map"
    # with the spacing given instead, the pupil is what the samples span
    m2 = map_to_measurement(padded, sample_mm=0.3)
    assert m2.pupil_mm == pytest.approx(2 * radius * 0.3)


def test_map_holes_do_not_move_the_centre_or_shrink_the_pupil():
    W = _disc_map(31)
    holed = W.copy()
    holed[5:9, 18:24] = np.nan  # a dropout inside the pupil, off centre
    full = map_to_measurement(W, pupil_mm=6.0)
    m = map_to_measurement(holed, pupil_mm=6.0)
    assert m.spacing_mm == full.spacing_mm
    assert m.n_points == full.n_points - 24
    # the same samples sit at the same places
    keep = np.isfinite(holed[np.isfinite(W)])
    np.testing.assert_allclose(m.x_mm, full.x_mm[keep], atol=1e-12)
    np.testing.assert_allclose(m.y_mm, full.y_mm[keep], atol=1e-12)
    assert m.meta["filled_holes"] == "24"


def test_map_csv_with_header_units_and_overrides(tmp_path):
    W = _disc_map(9)
    rows = "\n".join(",".join("nan" if np.isnan(v) else repr(float(v) * 1000) for v in r)
                     for r in W)
    path = _file(tmp_path, "map.csv", "# units: nm\n# sample_mm: 0.25\n# wavelength_nm: 633\n"
                                      f"# eye: od\n# provenance: test\n{rows}\n")
    m = read_map(path)
    np.testing.assert_allclose(m.values, W[np.isfinite(W)])  # nm → µm
    assert m.spacing_mm == 0.25 and m.wavelength_nm == 633 and m.side == "OD"
    assert m.meta["provenance"] == "test" and m.source == str(path)
    assert read_map(path, sample_mm=0.5).spacing_mm == 0.5
    assert read_map(path, wavelength_nm=550).wavelength_nm == 550


def test_map_in_waves_uses_the_wavelength(tmp_path):
    path = _file(tmp_path, "w.csv", "# units: waves\n# wavelength_nm: 500\n# sample_mm: 1\n"
                                    "nan,1,nan\n1,2,1\nnan,1,nan\n")
    m = read_map(path)
    assert sorted(m.values.tolist()) == [0.5, 0.5, 0.5, 0.5, 1.0]
    message = _error(read_map, _file(tmp_path, "x.csv", "# units: waves\n# sample_mm: 1\n1,2\n"))
    assert "wavelength" in message and "line 1" in message


def test_map_npy_read_by_content_whatever_the_suffix(tmp_path):
    W = _disc_map(11)
    path = tmp_path / "map.npy"
    np.save(path, W)
    other = tmp_path / "map.dat"
    other.write_bytes(path.read_bytes())
    for p in (path, other):
        assert detect_kind(p) == "map"
        m = read_measurement(p, pupil_mm=4.0)
        np.testing.assert_array_equal(m.values, W[np.isfinite(W)])


def test_map_pupil_larger_than_the_map_is_refused():
    message = str(pytest.raises(VrrInputError, map_to_measurement, _disc_map(11),
                                pupil_mm=9.0, sample_mm=0.5).value)
    assert "larger than the map covers" in message


def test_map_needs_a_scale():
    with pytest.raises(VrrInputError, match="--pupil-mm"):
        map_to_measurement(_disc_map(5))


# --- slopes and spots -------------------------------------------------------------------------


def test_slopes_table(tmp_path):
    path = _file(tmp_path, "s.csv", SLOPES)
    assert detect_kind(path) == "slopes"
    m = read_slopes(path)
    assert m.kind == "slopes" and m.values.shape == (3, 2)
    np.testing.assert_array_equal(m.x_mm, [-0.5, 0.5, 0.0])
    np.testing.assert_array_equal(m.values[1], [0.3, 0.4])
    assert m.pupil_mm == 6 and m.wavelength_nm == 840 and m.side == "OS"
    assert m.spacing_mm == 0.5  # the header's pitch
    assert m.meta["provenance"] == "typed in for a test"
    assert read_slopes(path, pupil_mm=5).pupil_mm == 5
    message = _error(read_slopes, path, pupil_mm=7)
    assert "--pupil-mm 7" in message and "6" in message


def test_slope_units_are_converted_and_other_columns_ignored(tmp_path):
    path = _file(tmp_path, "s.csv", "# pupil_diameter_mm: 6\n# wavelength_nm: 550\n"
                                    "flag,x_um,y_um,dwdx_urad,dwdy_urad,intensity\n"
                                    "1,500,-500,100,-200,0.9\n1,0,0,0,0,1\n")
    m = read_slopes(path)
    np.testing.assert_allclose(m.x_mm, [0.5, 0.0])
    np.testing.assert_allclose(m.y_mm, [-0.5, 0.0])
    np.testing.assert_allclose(m.values[0], [0.1, -0.2])
    assert m.spacing_mm == pytest.approx(np.hypot(0.5, 0.5))  # nearest-neighbour estimate


def test_spreadsheet_quotes_and_tabs(tmp_path):
    quoted = _file(tmp_path, "q.csv", SLOPES.replace("x_mm,y_mm,dwdx_mrad,dwdy_mrad",
                                                     '"x_mm","y_mm","dwdx_mrad","dwdy_mrad"'))
    tabs = _file(tmp_path, "t.tsv", SLOPES.replace(",", "\t"))
    for path in (quoted, tabs):
        np.testing.assert_array_equal(read_measurement(path).values,
                                      read_slopes(_file(tmp_path, "s.csv", SLOPES)).values)


def test_spot_displacements_are_slope_times_focal_length(tmp_path):
    path = _file(tmp_path, "spots.csv", "# pupil_diameter_mm: 6\n# wavelength_nm: 550\n"
                                        "# lenslet_focal_mm: 5\nx_mm,y_mm,dx_um,dy_um\n"
                                        "0.2,0.3,1.5,-2.5\n-0.2,0.3,0,5\n")
    m = read_measurement(path)
    assert m.kind == "slopes"
    np.testing.assert_allclose(m.values, [[0.3, -0.5], [0.0, 1.0]])  # µm / mm = mrad, same sign
    assert m.meta["read_as"] == "spot displacements"


def test_bundled_exports_read():
    for path in sorted(EXPORTS.glob("*.csv")):
        m = read_measurement(path)
        assert m.pupil_mm == 6.0 and m.wavelength_nm == 550 and m.side == "OD"
        assert m.kind == ("map" if path.stem.endswith("_map") else "slopes")
        assert "make_exports.py" in m.meta["provenance"]
        if m.kind == "map":
            assert m.spacing_mm == 0.1 and m.n_points > 2500
        else:
            assert m.spacing_mm == 0.4 and m.n_points == 148


# --- coefficient files are not measurements -----------------------------------------------------


def _coefficient_files(tmp_path):
    from vrr.wavefront.coefficients import read_coefficients, write_eye_json

    vrr_json = write_eye_json(tmp_path / "eye.json",
                              read_coefficients(BUNDLED / "case_myope_-3D.csv"))
    return {
        "vrr-eye CSV, index,value": (BUNDLED / "case_myope_-3D.csv", "format: vrr-eye"),
        "vrr-eye CSV, one value per line": (
            _file(tmp_path, "one.csv", "# pupil_mm: 6\n# ordering: noll\n0.1\n0.2\n0.3\n"),
            "ordering: noll"),
        "vrr JSON": (vrr_json, "'coefficients'"),
        "bare list": (_file(tmp_path, "bare.txt", "# my eye\n0\n0.1\n-0.2\n0.3\n"),
                      "one value per line"),
        "index,value without a header": (_file(tmp_path, "iv.csv", "0,0\n1,0.1\n4,0.3\n"),
                                         "index,value"),
    }


def test_coefficient_files_are_recognised_and_refused(tmp_path):
    for name, (path, why) in _coefficient_files(tmp_path).items():
        assert detect_kind(path) == "coefficients", name
        message = _error(read_measurement, path)
        assert "coefficient file" in message and why in message and "vrr eye" in message, name
    # forced to a map: the vrr-eye header still gives it away; a list is no 2-D grid
    message = _error(read_measurement, BUNDLED / "case_myope_-3D.csv", kind="map", sample_mm=1.0)
    assert "coefficient file" in message and "line 1" in message
    message = _error(read_map, _file(tmp_path, "bare.txt", "0\n0.1\n-0.2\n0.3\n"),
                     sample_mm=1.0)
    assert "2-D grid" in message and "4 × 1" in message and "vrr eye" in message


def test_legitimate_maps_are_still_maps(tmp_path):
    # the keys maps share with coefficient files (pupil_mm, units, eye, wavelength_nm) decide
    # nothing; a map's rows have several values; the smallest grid is 3 × 3
    W = _disc_map(5)
    rows = "\n".join(",".join("nan" if np.isnan(v) else repr(float(v)) for v in r) for r in W)
    path = _file(tmp_path, "map.csv", f"# pupil_mm: 2\n# units: um\n# eye: OS\n"
                                      f"# wavelength_nm: 550\n# version: 3\n{rows}\n")
    assert detect_kind(path) == "map"
    m = read_measurement(path)
    assert m.kind == "map" and m.n_points == np.isfinite(W).sum() and m.side == "OS"
    tiny = _file(tmp_path, "tiny.csv", "nan,1,nan\n1,2,1\nnan,1,nan\n")
    assert detect_kind(tiny) == "map" and read_map(tiny, sample_mm=1.0).n_points == 5
    for path in sorted(EXPORTS.glob("*.csv")):
        assert detect_kind(path) == ("map" if path.stem.endswith("_map") else "slopes")
    message = _error(read_map, _file(tmp_path, "two.csv", "1,2\n3,4\n5,6\n"), sample_mm=1.0)
    assert "2-D grid" in message and "3 × 2" in message
    npy = tmp_path / "col.npy"
    np.save(npy, np.ones((6, 1)))
    assert "2-D grid" in _error(read_map, npy, sample_mm=1.0)


# --- Zemax listing ------------------------------------------------------------------------------

ZEMAX = """Listing of Zernike Standard Coefficient Data

File : C:\\lens.zmx
Surface                   : Image
Wavelength                : 0.5000 µm
Peak to Valley (to chief) :   0.12 waves

Z    1     0.10000000   :   1
Z    2     0.00000000   :   4^(1/2) (p) * COS (A)
Z    3     0.20000000   :   4^(1/2) (p) * SIN (A)
Z    4    -0.40000000   :   3^(1/2) (2p^2 - 1)
Z   11     0.06000000   :   5^(1/2) (6p^4 - 6p^2 + 1)
"""


def test_zemax_listing_is_noll_in_waves(tmp_path):
    path = _file(tmp_path, "zemax.txt", ZEMAX)
    assert detect_kind(path) == "zemax"
    rec = read_zemax_zernike(path, pupil_mm=4.0)
    c = rec.coefficients_um
    assert c.size == 13 and rec.wavelength_nm == 500.0 and rec.pupil_mm == 4.0
    # Noll 1 = piston, 3 = y tilt (ANSI 1), 4 = defocus (ANSI 4), 11 = spherical (ANSI 12)
    assert c[0] == pytest.approx(0.05) and c[1] == pytest.approx(0.1)
    assert c[4] == pytest.approx(-0.2) and c[12] == pytest.approx(0.03)
    assert c[2] == 0 and c[3] == 0
    message = _error(read_measurement, path)
    assert "Zemax" in message


# --- malformed files --------------------------------------------------------------------------

MALFORMED = [
    ("empty", "", None, "empty"),
    ("blank", "\n  \n", None, "empty"),
    ("comments only", "# pupil_diameter_mm: 6\n# nothing else\n", None, "only comments"),
    ("prose", "These are my measurements\nfrom the clinic.\n", None, "no numbers"),
    ("binary", b"\x00\x01\x02\x03", None, "binary"),
    ("not utf-8", b"1,2\n\xff\xfe,3\n", None, "UTF-8"),
    ("all NaN map", "nan,nan\nNaN,nan\n", "map", "every value is NaN"),
    ("word among numbers", "1,2,3\n4,five,6\n7,8,9\n", "map", "line 2"),
    ("ragged map", "1,2,3\n4,5\n", "map", "line 2"),
    ("empty field", "1,,3\n", "map", "empty field"),
    ("inf in map", "1,inf\n2,3\n", "map", "infinite"),
    ("unknown map units", "# units: furlongs\n# sample_mm: 1\n1,2\n", "map", "unknown units"),
    ("bad header number", "# sample_mm: wide\n1,2\n", "map", "sample_mm must be a number"),
    ("duplicate key", "# sample_mm: 1\n# sample_mm: 2\n1\n", "map", "given twice"),
    ("missing column", "# pupil_diameter_mm: 6\n# wavelength_nm: 550\nx_mm,y_mm,dwdx_mrad\n"
                       "0,0,1\n", "slopes", "missing column dwdy_mrad"),
    ("column without unit", "# pupil_diameter_mm: 6\n# wavelength_nm: 550\nx,y,dwdx,dwdy\n"
                            "0,0,1,1\n", "slopes", "has no unit"),
    ("unknown slope units", "# pupil_diameter_mm: 6\n# wavelength_nm: 550\n"
                            "x_mm,y_mm,dwdx_deg,dwdy_deg\n0,0,1,1\n", "slopes", "unknown units"),
    ("NaN in slopes", SLOPES.replace("0.3,0.4", "nan,0.4"), "slopes", "line 8"),
    ("inf in slopes", SLOPES.replace("0.3,0.4", "0.3,-inf"), "slopes", "not finite"),
    ("word in slopes", SLOPES.replace("0.3,0.4", "0.3,oops"), "slopes", "'oops'"),
    ("ragged slopes", SLOPES.replace("0.3,0.4", "0.3"), "slopes", "line 8"),
    ("no lenslet rows", "# pupil_diameter_mm: 6\n# wavelength_nm: 550\n"
                        "x_mm,y_mm,dwdx_mrad,dwdy_mrad\n", "slopes", "no lenslet rows"),
    ("no pupil", SLOPES.replace("# pupil_diameter_mm: 6\n", ""), "slopes", "pupil_diameter_mm"),
    ("no wavelength", SLOPES.replace("# wavelength_nm: 840\n", ""), "slopes", "wavelength"),
    ("bad eye", SLOPES.replace("OS", "left"), "slopes", "unknown eye"),
    ("spots without focal length", "# pupil_diameter_mm: 6\n# wavelength_nm: 550\n"
                                   "x_mm,y_mm,dx_um,dy_um\n0,0,1,1\n", "slopes", "focal"),
    ("slopes and spots", "# pupil_diameter_mm: 6\n# wavelength_nm: 550\n"
                         "x_mm,y_mm,dwdx_mrad,dwdy_mrad,dx_um\n0,0,1,1,1\n", "slopes", "keep one"),
    ("map read as slopes", "1,2\n3,4\n", "slopes", "no column names"),
    ("slopes read as map", SLOPES, "map", "slope table"),
]


@pytest.mark.parametrize(("name", "content", "kind", "needle"), MALFORMED,
                         ids=[m[0] for m in MALFORMED])
def test_malformed_files_give_one_line_naming_file_and_problem(tmp_path, name, content, kind,
                                                               needle):
    path = _file(tmp_path, "bad.csv", content)
    message = _error(read_measurement, path, kind=kind or "auto", pupil_mm=None,
                     sample_mm=None if kind != "map" else 1.0)
    assert needle in message, message


@pytest.mark.parametrize("kind", ["auto", "map", "slopes"])
def test_missing_file_and_folder(tmp_path, kind):
    assert "no such file" in _error(read_measurement, tmp_path / "nope.csv", kind=kind)
    assert "folder" in _error(read_measurement, tmp_path, kind=kind)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes on this system")
@pytest.mark.parametrize("kind", ["auto", "map", "slopes"])
def test_fifo_is_refused_at_once(tmp_path, kind):
    fifo = tmp_path / "scan.csv"
    os.mkfifo(fifo)
    box = without_blocking(lambda path: read_measurement(
        path, kind=kind, sample_mm=1.0 if kind == "map" else None), fifo)
    message = str(box.get("error"))
    assert isinstance(box.get("error"), VrrInputError), message
    assert str(fifo) in message and "FIFO" in message and "\n" not in message


def _map_text(W, fmt=repr):
    return "\n".join(",".join("nan" if np.isnan(v) else fmt(float(v)) for v in r) for r in W)


def test_absurd_wavefront_values_are_refused_naming_line_column_and_value(tmp_path):
    # a value of 1e300 went on to the fit, which overflowed: nlopt failed with an empty message
    W = _disc_map(7)
    W[3, 4] = 1e300
    message = _error(read_map, _file(tmp_path, "big.csv", "# sample_mm: 0.5\n" + _map_text(W)))
    assert "line 5, column 5" in message and "1e+300 µm" in message and "10000 µm" in message
    npy = tmp_path / "big.npy"
    np.save(npy, W)
    assert "row 3, column 4" in _error(read_map, npy, sample_mm=0.5)
    # the bound applies after the unit conversion: 2e7 nm = 2e4 µm is refused, 9e6 nm is not
    W[3, 4] = 2e7
    message = _error(read_map, _file(tmp_path, "nm.csv", "# units: nm\n# sample_mm: 0.5\n"
                                     + _map_text(W)))
    assert "2e+07 nm = 20000 µm" in message
    W[3, 4] = 9e6
    ok = read_map(_file(tmp_path, "ok.csv", "# units: nm\n# sample_mm: 0.5\n" + _map_text(W)))
    assert ok.values.max() == pytest.approx(9e3)
    # built in code, the Measurement itself refuses, naming the sample
    with pytest.raises(VrrInputError, match=r"sample 1 at \(1, 0\) mm .* 1e\+300 mrad"):
        Measurement("slopes", [0, 1], [0, 0], [[0, 0], [1e300, 1]], 6.0)
    with pytest.raises(VrrInputError, match="sample 0 has x_mm = 1e"):
        Measurement("map", [1e300], [0], [0], 6.0)


@pytest.mark.parametrize(("row", "needle"), [
    ("0.3,1e300", "line 8: dwdy_mrad = 1e+300"),
    ("-1e300,0.4", "line 8: dwdx_mrad = -1e+300"),
])
def test_absurd_slopes_are_refused_naming_line_column_and_value(tmp_path, row, needle):
    message = _error(read_slopes, _file(tmp_path, "s.csv", SLOPES.replace("0.3,0.4", row)))
    assert needle in message and "1000 mrad" in message
    spots = _file(tmp_path, "spots.csv", "# pupil_diameter_mm: 6\n# wavelength_nm: 550\n"
                                         "# lenslet_focal_mm: 5\nx_mm,y_mm,dx_um,dy_um\n"
                                         "0.2,0.3,1.5,-2.5\n-0.2,0.3,0,6e3\n")
    message = _error(read_slopes, spots)  # 6000 µm / 5 mm = 1200 mrad
    assert "line 6: dy_um = 6000 is a slope of 1200 mrad" in message
    far = _file(tmp_path, "far.csv", SLOPES.replace("0.5,0.0,0.3", "5e3,0.0,0.3"))
    assert "x_mm = 5000 is a position" in _error(read_slopes, far)


def test_bad_npy_files(tmp_path):
    path = tmp_path / "m.npy"
    np.save(path, np.zeros((2, 2, 2)))
    assert "2-D" in _error(read_map, path, sample_mm=1)
    np.save(path, np.array([["a", "b"]]))
    assert "numbers" in _error(read_map, path, sample_mm=1)
    np.save(path, np.array([[1.0, np.inf]]))
    assert "row 0, column 1" in _error(read_map, path, sample_mm=1)
    np.save(path, np.full((3, 3), np.nan))
    assert "NaN" in _error(read_map, path, sample_mm=1)
    path.write_bytes(b"\x93NUMPY garbage")
    assert "NumPy" in _error(read_map, path, sample_mm=1)
    np.save(path, np.ones((2, 2)))
    assert "wavefront map" in _error(read_slopes, path)


def test_sample_mm_is_refused_for_slopes(tmp_path):
    path = _file(tmp_path, "s.csv", SLOPES)
    assert "--sample-mm" in _error(read_measurement, path, sample_mm=0.1)


def test_bad_kind():
    with pytest.raises(VrrInputError, match="'auto', 'map', 'slopes'"):
        read_measurement("x.csv", kind="spots")


# --- the dataclass ------------------------------------------------------------------------------


def test_measurement_validates_its_arrays():
    ok = dict(kind="slopes", x_mm=[0, 1], y_mm=[0, 0], values=[[0, 0], [1, 1]], pupil_mm=6)
    m = Measurement(**ok)
    assert m.values.dtype == np.float64 and not m.values.flags.writeable
    assert m.n_values == 4
    for bad, needle in [({"kind": "spots"}, "kind"), ({"values": [0, 1]}, "shape"),
                        ({"y_mm": [0]}, "same length"), ({"pupil_mm": -1}, "pupil_mm"),
                        ({"x_mm": [0, np.nan]}, "finite"), ({"side": "L"}, "side"),
                        ({"spacing_mm": 0}, "spacing_mm"), ({"wavelength_nm": 5}, "300")]:
        with pytest.raises(VrrInputError, match=needle):
            Measurement(**{**ok, **bad})
