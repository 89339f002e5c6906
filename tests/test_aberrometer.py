"""Coefficient file readers and writers: each format, index and unit conversion, every bad input."""

import json
import os
from pathlib import Path

import numpy as np
import pytest
from conftest import without_blocking

from vrr.errors import VrrInputError
from vrr.wavefront.coefficients import (
    CoefficientRecord,
    read_coefficients,
    write_eye,
    write_eye_csv,
    write_eye_json,
)

BUNDLED = Path(__file__).resolve().parent.parent / "wavefronts"
RHO_TABLE = (Path(__file__).resolve().parent.parent / "vrr" / "optics" / "data"
             / "berendschot2001_sce_rho.tsv")


def _file(tmp_path, name, content):
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    return path


def _error(path, **kw):
    """The one-line message read_coefficients gives for ``path``; it always names the file."""
    with pytest.raises(VrrInputError) as info:
        read_coefficients(path, **kw)
    message = str(info.value)
    assert "\n" not in message
    assert str(path) in message
    assert "Traceback" not in message
    return message


# --- bare lists -------------------------------------------------------------------------------


def test_bare_list_is_osa_j_from_0_in_um(tmp_path):
    path = _file(tmp_path, "eye.txt", "# my eye\n0\n\n0.1\n-0.2\n  0.3  \n# note\n0.05\n")
    rec = read_coefficients(path)
    np.testing.assert_array_equal(rec.coefficients_um, [0, 0.1, -0.2, 0.3, 0.05])
    assert rec.coefficients_um.dtype == np.float64
    assert rec.pupil_mm is None and rec.wavelength_nm is None and rec.side is None
    assert rec.source == str(path)


def test_bare_list_with_crlf_and_bom(tmp_path):
    path = _file(tmp_path, "eye.txt", "\ufeff0.5\r\n-0.25\r\n")
    np.testing.assert_array_equal(read_coefficients(path).coefficients_um, [0.5, -0.25])


def test_bare_list_single_eye_index_zero_only(tmp_path):
    path = _file(tmp_path, "eye.txt", "0\n0.1\n0.2\n")
    assert read_coefficients(path, eye_index=0).coefficients_um.size == 3
    message = _error(path, eye_index=1)
    assert "--eye-index 1" in message and "valid: 0" in message


# --- several eyes in one file -------------------------------------------------------------------


def test_column_per_eye_isetbio_table():
    path = BUNDLED / "sampleZernikeCoeffs.tsv"
    table = np.loadtxt(path)
    assert table.shape == (66, 9)
    for k in (0, 3, 8):
        rec = read_coefficients(path, eye_index=k)
        np.testing.assert_array_equal(rec.coefficients_um, table[:, k])
    # the bundled per-eye copies are the same columns
    np.testing.assert_array_equal(read_coefficients(BUNDLED / "isetbio_eye3.csv").coefficients_um,
                                  table[:, 3])


def test_row_per_eye_indiana_sample():
    path = BUNDLED / "indiana_60_OD_sample.csv"
    rec = read_coefficients(path, eye_index=0)
    assert rec.coefficients_um.shape == (36,)
    assert rec.coefficients_um[0] == 0.4306441636  # first value of the first row, verbatim
    assert rec.pupil_mm == 6.0  # from "pupil 6.0 mm" in the # header
    assert rec.side == "OD"  # "OD ... (OD NOT mirrored)": one side named
    assert rec.wavelength_nm is None  # the file does not say
    for row in range(5):
        own = read_coefficients(BUNDLED / f"indiana_60_OD_r{row:02d}.csv")
        np.testing.assert_array_equal(read_coefficients(path, eye_index=row).coefficients_um,
                                      own.coefficients_um)


def test_multi_eye_file_without_index_names_count_and_option():
    message = _error(BUNDLED / "indiana_60_OD_sample.csv")
    assert "5 eyes" in message and "--eye-index" in message and "0..4" in message
    message = _error(BUNDLED / "sampleZernikeCoeffs.tsv")
    assert "9 eyes" in message and "column" in message


@pytest.mark.parametrize("index", [5, 99, -1])
def test_eye_index_out_of_range_names_valid_range(index):
    message = _error(BUNDLED / "indiana_60_OD_sample.csv", eye_index=index)
    assert f"--eye-index {index}" in message and "0..4" in message


def _table(rows, cols, sep):
    values = np.arange(rows * cols, dtype=float).reshape(rows, cols) / 100
    return values, "\n".join(sep.join(repr(float(v)) for v in row) for row in values) + "\n"


@pytest.mark.parametrize(("rows", "cols", "sep", "layout"), [
    (4, 6, " ", "rows"),      # 6 = complete order count along the columns only: rows = eyes
    (10, 4, ",", "columns"),  # 10 = complete along the rows only: columns = eyes, despite commas
    (3, 6, ",", "rows"),      # both complete: comma → one row per eye
    (3, 6, "\t", "columns"),  # both complete: tab → one column per eye
    (4, 5, ",", "rows"),      # neither complete: comma → rows
    (4, 5, " ", "columns"),   # neither: whitespace → columns
])
def test_layout_from_shape_then_delimiter(tmp_path, rows, cols, sep, layout):
    values, text = _table(rows, cols, sep)
    path = _file(tmp_path, "eyes.txt", text)
    eyes = values if layout == "rows" else values.T
    rec = read_coefficients(path, eye_index=1)
    np.testing.assert_array_equal(rec.coefficients_um, eyes[1])
    assert rec.meta["eye_index"] == "1"


def test_layout_override(tmp_path):
    values, text = _table(4, 6, ",")
    path = _file(tmp_path, "eyes.csv", text)
    np.testing.assert_array_equal(read_coefficients(path, eye_index=2, layout="columns")
                                  .coefficients_um, values[:, 2])
    np.testing.assert_array_equal(read_coefficients(path, eye_index=2, layout="rows")
                                  .coefficients_um, values[2])


def test_indiana_header_parsed_defensively(tmp_path):
    body = "0.1,0.2,0.3\n0.4,0.5,0.6\n"
    os_file = _file(tmp_path, "os.csv", "# OS per-eye coeffs, microns, pupil 4.5 mm\n" + body)
    rec = read_coefficients(os_file, eye_index=1)
    assert (rec.pupil_mm, rec.side) == (4.5, "OS")
    assert "pupil 4.5 mm" in rec.meta["comment"]
    both = _file(tmp_path, "both.csv", "# pooled OS and mirrored OD eyes, pupil diameter 6 mm\n"
                 + body)
    rec = read_coefficients(both, eye_index=0)
    assert (rec.pupil_mm, rec.side) == (6.0, None)  # both sides named: unknown
    other = _file(tmp_path, "other.csv", "# ODDS and ends; 3 mm pupil\n" + body)
    rec = read_coefficients(other, eye_index=0)
    assert (rec.pupil_mm, rec.side) == (3.0, None)  # 'ODDS' is not OD
    none = _file(tmp_path, "none.csv", "# Note: nothing useful here\n" + body)
    rec = read_coefficients(none, eye_index=0)
    assert (rec.pupil_mm, rec.side) == (None, None)


# --- vrr self-describing CSV --------------------------------------------------------------------


def test_vrr_csv_header_one_value_per_line(tmp_path):
    path = _file(tmp_path, "eye.csv", "\n".join([
        "# format: vrr-eye", "# pupil_mm: 5.5", "# wavelength_nm: 555", "# ordering: ansi",
        "# units: um", "# eye: os", "# device: COAS", "# date: 2024-03-01", "# age_years: 41",
        "# provenance: clinic X", "# operator: JS", "# a free comment without a colon",
        "0", "0", "0", "0.1", "-0.2", ""]))
    rec = read_coefficients(path)
    np.testing.assert_array_equal(rec.coefficients_um, [0, 0, 0, 0.1, -0.2])
    assert (rec.pupil_mm, rec.wavelength_nm, rec.side) == (5.5, 555.0, "OS")
    assert (rec.device, rec.date, rec.age_years) == ("COAS", "2024-03-01", 41.0)
    assert rec.meta == {"provenance": "clinic X", "operator": "JS"}


def test_vrr_csv_index_value_lines_fill_gaps_with_zero(tmp_path):
    path = _file(tmp_path, "eye.csv", "# pupil_mm: 6\n4, 0.25\n12,0.05\n3,-0.1\n")
    rec = read_coefficients(path)
    expected = np.zeros(13)
    expected[[3, 4, 12]] = [-0.1, 0.25, 0.05]
    np.testing.assert_array_equal(rec.coefficients_um, expected)
    assert rec.wavelength_nm is None


# Noll index → OSA/ANSI index: defocus, primary spherical, vertical and horizontal coma, tilts,
# astigmatism (Noll 1976 Table 1; ANSI Z80.28).
NOLL_TO_ANSI = {4: 4, 11: 12, 7: 7, 8: 8, 2: 2, 3: 1, 5: 3, 6: 5, 9: 6, 10: 9, 1: 0}


@pytest.mark.parametrize(("noll", "ansi"), sorted(NOLL_TO_ANSI.items()))
def test_noll_ordering_maps_to_ansi(tmp_path, noll, ansi):
    path = _file(tmp_path, "eye.csv", f"# ordering: noll\n{noll},0.7\n")
    rec = read_coefficients(path)
    assert rec.coefficients_um[ansi] == 0.7
    assert np.count_nonzero(rec.coefficients_um) == 1


def test_noll_one_value_per_line_starts_at_1(tmp_path):
    # Noll 1..11 = 1..11; ANSI j holds the Noll index that maps to it.
    path = _file(tmp_path, "eye.csv", "# ordering: NOLL\n" + "\n".join(map(str, range(1, 12))))
    c = read_coefficients(path).coefficients_um
    for noll, ansi in NOLL_TO_ANSI.items():
        assert c[ansi] == noll
    assert c[10] == c[11] == 0  # Noll 15 and 13 (n = 4, m = −4, −2) were not given


def test_units_nm_and_waves(tmp_path):
    nm = _file(tmp_path, "nm.csv", "# units: nm\n0\n0\n0\n0\n250\n")
    assert read_coefficients(nm).coefficients_um[4] == pytest.approx(0.25, rel=1e-15)
    waves = _file(tmp_path, "w.csv", "# units: waves\n# wavelength_nm: 633\n0\n0\n0\n0\n0.5\n")
    rec = read_coefficients(waves)
    assert rec.coefficients_um[4] == pytest.approx(0.3165, rel=1e-12)
    assert rec.wavelength_nm == 633.0
    microns = _file(tmp_path, "u.csv", "# units: µm\n0.5\n")
    assert read_coefficients(microns).coefficients_um[0] == 0.5


# --- vrr JSON ---------------------------------------------------------------------------------


def _json(tmp_path, doc, name="eye.json"):
    return _file(tmp_path, name, json.dumps(doc))


def test_json_full(tmp_path):
    doc = {"format": "vrr-eye", "version": 1, "pupil_mm": 6, "wavelength_nm": 550,
           "ordering": "ansi", "units": "um", "eye": "OD", "device": "iTrace", "date": "2020-01-02",
           "age_years": 63.5, "provenance": "test", "site": 3,
           "coefficients": [0, 0, 0, 0.01, 1.5, -0.02, 0, 0, 0, 0, 0, 0, 0.2]}
    rec = read_coefficients(_json(tmp_path, doc))
    np.testing.assert_array_equal(rec.coefficients_um, doc["coefficients"])
    assert (rec.pupil_mm, rec.wavelength_nm, rec.side) == (6.0, 550.0, "OD")
    assert (rec.device, rec.date, rec.age_years) == ("iTrace", "2020-01-02", 63.5)
    assert rec.meta == {"provenance": "test", "site": "3"}


def test_json_noll_waves_and_nm(tmp_path):
    noll = read_coefficients(_json(tmp_path, {"ordering": "noll", "units": "waves",
                                              "wavelength_nm": 500,
                                              "coefficients": [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1]}))
    assert noll.coefficients_um[12] == pytest.approx(0.5, rel=1e-15)  # Noll 11 → ANSI 12
    assert noll.coefficients_um.size == 13
    nm = read_coefficients(_json(tmp_path, {"units": "nm", "coefficients": [0, 100]}, "b.json"))
    np.testing.assert_allclose(nm.coefficients_um, [0, 0.1], rtol=1e-15)


def test_json_detected_by_content(tmp_path):
    path = _file(tmp_path, "eye.txt", '  {"coefficients": [0.1, 0.2]}')
    np.testing.assert_array_equal(read_coefficients(path).coefficients_um, [0.1, 0.2])


# --- writers ----------------------------------------------------------------------------------


def _record(**kw):
    fields = dict(coefficients_um=np.array([0.0, 1e-3, -2.5e-2, 0.1, 1 / 3, -0.7, 1e-17]),
                  pupil_mm=5.7, wavelength_nm=587.6, side="OS", device="Zywave", date="2019-05-04",
                  age_years=33.0, meta={"provenance": "synthetic, seed-free", "clinic": "A"})
    fields.update(kw)
    return CoefficientRecord(**fields)


@pytest.mark.parametrize("suffix", [".csv", ".json"])
def test_round_trip(tmp_path, suffix):
    rec = _record()
    out = write_eye(tmp_path / f"eye{suffix}", rec)
    back = read_coefficients(out)
    assert back.source == str(out)
    assert back == CoefficientRecord(**{**rec.__dict__, "source": str(out)})
    assert [p.name for p in tmp_path.iterdir()] == [out.name]  # no temporary file left


@pytest.mark.parametrize("writer", [write_eye_csv, write_eye_json])
def test_round_trip_unknowns_stay_unknown(tmp_path, writer):
    rec = CoefficientRecord(coefficients_um=np.array([0.25]), pupil_mm=None, wavelength_nm=None,
                            side=None)
    back = read_coefficients(writer(tmp_path / "eye.out", rec))
    assert back.coefficients_um.tolist() == [0.25]
    assert (back.pupil_mm, back.wavelength_nm, back.side, back.device, back.age_years) == (
        None, None, None, None, None)
    assert back.meta == {}


def test_writer_refuses_to_overwrite_without_force(tmp_path):
    path = write_eye_csv(tmp_path / "eye.csv", _record())
    before = path.read_bytes()
    with pytest.raises(VrrInputError, match="--force"):
        write_eye_csv(path, _record(pupil_mm=3.0))
    assert path.read_bytes() == before
    write_eye_csv(path, _record(pupil_mm=3.0), force=True)
    assert read_coefficients(path).pupil_mm == 3.0
    with pytest.raises(VrrInputError, match="input"):
        write_eye_json(path, _record(), force=True, inputs=[path])


def test_write_eye_unknown_suffix(tmp_path):
    with pytest.raises(VrrInputError, match=r"\.txt"):
        write_eye(tmp_path / "eye.txt", _record())


@pytest.mark.parametrize("meta", [{"units": "nm"}, {"coefficients": "x"}, {"bad key": "x"}])
def test_writer_rejects_meta_keys_it_cannot_store(tmp_path, meta):
    with pytest.raises(VrrInputError, match="meta key"):
        write_eye_json(tmp_path / "eye.json", _record(meta=meta))


def test_record_validates_and_is_read_only():
    rec = _record()
    with pytest.raises(ValueError, match="read-only"):
        rec.coefficients_um[0] = 1.0
    with pytest.raises(VrrInputError, match="finite"):
        _record(coefficients_um=np.array([0.0, np.nan]))
    with pytest.raises(VrrInputError, match="pupil_mm"):
        _record(pupil_mm=0.0)
    with pytest.raises(VrrInputError, match="wavelength_nm"):
        _record(wavelength_nm=0.55)
    with pytest.raises(VrrInputError, match="side"):
        _record(side="right")
    with pytest.raises(VrrInputError, match="1-D"):
        _record(coefficients_um=np.zeros((2, 3)))


# --- malformed input: one line naming the file, the line or field, the problem and the fix


def test_missing_file(tmp_path):
    assert "no such file" in _error(tmp_path / "absent.csv")


@pytest.mark.parametrize("content", ["", "   \n\n\t\n"])
def test_empty_file(tmp_path, content):
    assert "empty" in _error(_file(tmp_path, "e.csv", content))


def test_comments_only(tmp_path):
    assert "no coefficients" in _error(_file(tmp_path, "c.csv", "# just a note\n# another\n"))


def test_vrr_header_without_values(tmp_path):
    assert "no coefficients" in _error(_file(tmp_path, "h.csv", "# pupil_mm: 6\n"))


def test_prose(tmp_path):
    message = _error(_file(tmp_path, "p.txt", "Dear colleague,\nplease find the eye attached.\n"))
    assert "no numbers" in message and "line 1" in message


@pytest.mark.parametrize("content", [b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", b"0.1\n\x00\n0.2\n"])
def test_binary_nul(tmp_path, content):
    assert "binary" in _error(_file(tmp_path, "b.csv", content))


def test_undecodable_bytes(tmp_path):
    message = _error(_file(tmp_path, "latin1.csv", "# units: \xb5m\n0.1\n".encode("latin-1")))
    assert "UTF-8" in message and "0xb5" in message


def test_word_among_numbers_names_line_and_word(tmp_path):
    message = _error(_file(tmp_path, "w.csv", "0.1\n0.2\n0.3 abc\n0.4\n"))
    assert "line 3" in message and "'abc'" in message
    message = _error(_file(tmp_path, "h.csv", "j,value\n0,0.1\n1,0.2\n"))
    assert "line 1" in message and "'j'" in message


@pytest.mark.parametrize("token", ["nan", "NaN", "inf", "-Infinity", "1e999"])
def test_non_finite_values(tmp_path, token):
    message = _error(_file(tmp_path, "n.csv", f"0.1\n{token}\n0.3\n"))
    assert "line 2" in message and "finite" in message


def test_non_finite_value_in_vrr_csv(tmp_path):
    message = _error(_file(tmp_path, "n.csv", "# units: um\n4,nan\n"))
    assert "line 2" in message and "finite" in message


@pytest.mark.parametrize(("key", "value", "valid"), [
    ("units", "mm", "um"), ("ordering", "fringe", "noll"), ("eye", "right", "OD")])
def test_unknown_choice(tmp_path, key, value, valid):
    path = _file(tmp_path, "u.csv", f"# format: vrr-eye\n# {key}: {value}\n0.1\n")
    message = _error(path)
    assert "line 2" in message and key in message and repr(value) in message and valid in message


@pytest.mark.parametrize(("key", "value", "valid"), [
    ("units", "mm", "um"), ("ordering", "fringe", "noll"), ("eye", "OU", "OS")])
def test_unknown_choice_json(tmp_path, key, value, valid):
    message = _error(_json(tmp_path, {key: value, "coefficients": [0.1]}))
    assert key in message and repr(value) in message and valid in message


def test_ragged_rows(tmp_path):
    message = _error(_file(tmp_path, "r.csv", "0.1,0.2,0.3\n0.4,0.5,0.6\n0.7,0.8\n"))
    assert "line 3" in message and "2 value(s)" in message and "line 1 has 3" in message


def test_ragged_vrr_csv(tmp_path):
    message = _error(_file(tmp_path, "r.csv", "# units: um\n0,0.1\n0.2\n"))
    assert "line 3" in message and "index,value" in message


def test_too_many_columns_in_vrr_csv(tmp_path):
    message = _error(_file(tmp_path, "r.csv", "# units: um\n0,0.1,7\n"))
    assert "line 2" in message and "3 values" in message


def test_empty_field(tmp_path):
    message = _error(_file(tmp_path, "f.csv", "0.1,,0.3\n"))
    assert "line 1" in message and "column 2" in message


@pytest.mark.parametrize("pupil", ["0", "-3", "0.0"])
def test_pupil_not_positive(tmp_path, pupil):
    message = _error(_file(tmp_path, "p.csv", f"# units: um\n# pupil_mm: {pupil}\n0.1\n"))
    assert "line 2" in message and "pupil_mm" in message and "> 0" in message


def test_pupil_not_positive_json(tmp_path):
    message = _error(_json(tmp_path, {"pupil_mm": -1, "coefficients": [0.1]}))
    assert "pupil_mm" in message and "> 0" in message


@pytest.mark.parametrize("wavelength", ["250", "1200", "0.55", "5.5e-07"])
def test_wavelength_out_of_range(tmp_path, wavelength):
    path = _file(tmp_path, "w.csv", f"# wavelength_nm: {wavelength}\n0.1\n")
    message = _error(path)
    assert "line 1" in message and "wavelength_nm" in message and "300–1100 nm" in message


def test_wavelength_out_of_range_json(tmp_path):
    message = _error(_json(tmp_path, {"wavelength_nm": 0.55, "coefficients": [0.1]}))
    assert "wavelength_nm" in message and "300–1100" in message


@pytest.mark.parametrize(("key", "value"), [("pupil_mm", "six"), ("age_years", "old"),
                                            ("wavelength_nm", "550 nm")])
def test_header_number_not_a_number(tmp_path, key, value):
    message = _error(_file(tmp_path, "x.csv", f"# units: um\n# {key}: {value}\n0.1\n"))
    assert "line 2" in message and key in message and "number" in message


def test_waves_without_wavelength(tmp_path):
    message = _error(_file(tmp_path, "w.csv", "# units: waves\n0.1\n"))
    assert "line 1" in message and "wavelength_nm" in message
    assert "wavelength_nm" in _error(_json(tmp_path, {"units": "waves", "coefficients": [1]}))


def test_duplicate_header_key(tmp_path):
    message = _error(_file(tmp_path, "d.csv", "# pupil_mm: 6\n# pupil_mm: 5\n0.1\n"))
    assert "line 2" in message and "twice" in message


def test_bad_and_duplicate_index(tmp_path):
    message = _error(_file(tmp_path, "i.csv", "# units: um\n0,0.1\n2.5,0.2\n"))
    assert "line 3" in message and "index 2.5" in message
    message = _error(_file(tmp_path, "n.csv", "# ordering: noll\n0,0.1\n"))
    assert "line 2" in message and "start at 1" in message
    message = _error(_file(tmp_path, "d.csv", "# units: um\n4,0.1\n4,0.2\n"))
    assert "line 3" in message and "twice" in message
    message = _error(_file(tmp_path, "h.csv", "# units: um\n1e9,0.1\n"))
    assert "line 2" in message and "index" in message


def test_unknown_format_and_version(tmp_path):
    message = _error(_file(tmp_path, "f.csv", "# format: zemax\n0.1\n"))
    assert "line 1" in message and "'zemax'" in message and "vrr-eye" in message
    message = _error(_json(tmp_path, {"format": "vrr-eye", "version": 7, "coefficients": [1]}))
    assert "version" in message


def test_invalid_json(tmp_path):
    message = _error(_file(tmp_path, "j.json", '{"pupil_mm": 6,\n "coefficients": [0.1, ]\n}'))
    assert "invalid JSON" in message and "line 2" in message


def test_json_not_an_object(tmp_path):
    assert "object" in _error(_file(tmp_path, "j.json", "[0.1, 0.2]"))


@pytest.mark.parametrize(("coefficients", "expected"), [
    (None, "no 'coefficients'"), ("0.1 0.2", "list"), ([], "non-empty"), ({"4": 1}, "list"),
    ([0.1, "abc"], "coefficients[1]"), ([0.1, None], "coefficients[1]"),
    ([True, 0.1], "coefficients[0]"), ([0.1, [0.2]], "coefficients[1]")])
def test_json_coefficients_missing_or_ill_typed(tmp_path, coefficients, expected):
    doc = {"pupil_mm": 6} if coefficients is None else {"coefficients": coefficients}
    message = _error(_json(tmp_path, doc))
    assert expected in message


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_json_non_finite(tmp_path, literal):
    message = _error(_file(tmp_path, "n.json", f'{{"coefficients": [0.1, {literal}]}}'))
    assert "coefficients[1]" in message and "finite" in message


@pytest.mark.parametrize(("key", "value"), [("pupil_mm", "6 mm"), ("pupil_mm", True),
                                            ("age_years", [40])])
def test_json_ill_typed_fields(tmp_path, key, value):
    message = _error(_json(tmp_path, {key: value, "coefficients": [0.1]}))
    assert key in message and "number" in message


def test_bad_options(tmp_path):
    path = _file(tmp_path, "eye.txt", "0.1\n")
    with pytest.raises(VrrInputError, match="layout"):
        read_coefficients(path, layout="diagonal")
    with pytest.raises(VrrInputError, match="--eye-index"):
        read_coefficients(path, eye_index=1.5)
    vrr_file = _file(tmp_path, "eye.csv", "# units: um\n0.1\n")
    assert "--layout" in _error(vrr_file, layout="rows")
    assert "--eye-index 2" in _error(vrr_file, eye_index=2)


def test_folder_instead_of_file(tmp_path):
    assert "folder" in _error(tmp_path)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes on this system")
def test_fifo_is_refused_at_once(tmp_path):
    from vrr.optics.eye import Eye

    fifo = tmp_path / "eye.csv"
    os.mkfifo(fifo)
    for call in (read_coefficients, Eye.from_file):
        error = without_blocking(call, fifo).get("error")
        assert isinstance(error, VrrInputError), error
        message = str(error)
        assert str(fifo) in message and "FIFO" in message and "regular file" in message
        assert "\n" not in message


def test_bare_list_is_capped_like_the_indexed_form(tmp_path):
    # j = 0..9999 is the indexed form's range: 10 000 values are read, 10 001 refused at once
    assert read_coefficients(_file(tmp_path, "ok.txt", "0\n" * 10_000)).coefficients_um.size \
        == 10_000
    message = _error(_file(tmp_path, "big.txt", "0\n" * 10_001))
    assert "10001 coefficients" in message and "cap of 10000" in message
    message = _error(_file(tmp_path, "big.csv", "# pupil_mm: 6\n" + "0\n" * 10_001))
    assert "10001 coefficients" in message and "cap of 10000" in message
    message = _error(_file(tmp_path, "noll.csv", "# ordering: noll\n" + "0\n" * 10_000))
    assert "10000 coefficients" in message and "cap of 9999" in message
    message = _error(_file(tmp_path, "big.json", json.dumps({"coefficients": [0] * 10_001})))
    assert "10001 coefficients" in message and "cap of 10000" in message
    message = _error(_file(tmp_path, "rows.csv", ("0," * 10_000 + "0\n") * 2), eye_index=0)
    assert "10001 coefficients" in message and "one eye per row" in message


# --- bundled eyes -----------------------------------------------------------------------------

BUNDLED_EYES = sorted(p.name for p in BUNDLED.glob("*.csv") if p.name != "indiana_60_OD_sample.csv")


def test_bundled_set_is_complete():
    names = set(BUNDLED_EYES)
    assert {f"isetbio_eye{k}.csv" for k in range(9)} <= names
    assert "autrusseau_standard_observer.csv" in names
    indiana = {n for n in names if n.startswith("indiana_")}
    # the clinical cases are built on the same bundled Indiana eyes: no further eyes shipped
    eyes = {tuple(n.removesuffix(".csv").split("_")[2:]) for n in indiana}  # (side, row)
    assert len(eyes) <= 10  # the terms: ship only a few eyes
    assert (BUNDLED / "LICENSE-IAS.txt").read_text(encoding="utf-8").count("research") >= 1


@pytest.mark.parametrize("name", BUNDLED_EYES)
def test_bundled_eye_loads(name):
    rec = read_coefficients(BUNDLED / name)
    assert np.all(np.isfinite(rec.coefficients_um))
    assert rec.coefficients_um.size in (15, 28, 36, 66)  # complete radial orders 4, 6, 7, 10
    assert rec.pupil_mm is not None and rec.wavelength_nm is not None
    assert rec.meta["provenance"]
    if name.startswith("indiana_"):
        _, pupil, side, _ = name.split("_")
        assert (rec.pupil_mm, rec.side, rec.wavelength_nm) == (int(pupil) / 10, side, 550.0)
        assert "Thibos" in rec.meta["provenance"] and "LICENSE-IAS" in rec.meta["provenance"]
    elif name.startswith("isetbio_"):
        assert (rec.pupil_mm, rec.wavelength_nm) == (6.0, 550.0)
        assert np.all(rec.coefficients_um[[0, 1, 2, 4]] == 0)  # zeroed in ISETBio's source
    elif name.startswith("case_"):
        assert (rec.pupil_mm, rec.wavelength_nm) == (6.0, 550.0)
        assert "make_cases.py" in rec.meta["provenance"] and "LICENSE-IAS" in rec.meta["provenance"]
    else:
        assert (rec.pupil_mm, rec.wavelength_nm) == (6.0, 570.0)


def test_indiana_fellow_eyes_and_pupils_bundled():
    for row in range(5):
        for side in ("OD", "OS"):
            assert (BUNDLED / f"indiana_60_{side}_r{row:02d}.csv").exists()
    small = read_coefficients(BUNDLED / "indiana_30_OD_r00.csv")
    assert small.pupil_mm == 3.0 and small.coefficients_um.size == 15


def test_berendschot_rho_table():
    text = RHO_TABLE.read_text(encoding="utf-8")
    assert text.startswith("#") and "Berendschot" in text
    lines = text.splitlines()
    header_at = next(i for i, line in enumerate(lines) if not line.startswith("#"))
    assert lines[header_at].split("\t") == ["wavelength_nm", "rho_per_mm2"]
    table = np.loadtxt(RHO_TABLE, delimiter="\t", skiprows=header_at + 1, encoding="utf-8")
    wavelength, rho = table.T
    assert wavelength[0] == 400.0 and wavelength[-1] == 750.0
    assert np.all(np.diff(wavelength) > 0)
    assert np.all((rho > 0.03) & (rho < 0.08))
    assert rho[np.argmin(abs(wavelength - 550))] == pytest.approx(0.046, abs=0.005)


def test_a_vrr_eye_file_cut_off_part_way_is_refused(tmp_path):
    """The writer states `terms:` and ends every line: a copy that stopped after j = 0 (which
    read as a perfect eye), inside j = 18 (which lost j = 18–35) or inside the last value is
    refused as cut off; the whole file reads."""
    whole = Path("wavefronts/case_myope_-3D.csv").read_bytes()
    assert b"# terms: 36\n" in whole
    start = whole.index(b"\n0,") + 1  # the first coefficient line
    j18 = whole.index(b"\n18,") + 5
    for size in (whole.index(b"\n", start) + 1, j18, len(whole) - 3):
        cut = _file(tmp_path, f"cut{size}.csv", whole[:size].decode())
        with pytest.raises(VrrInputError, match=r"(terms: 36, the file holds \d+|has no line "
                                                r"end): the file looks cut off|it looks cut off"):
            read_coefficients(cut)
    assert len(read_coefficients("wavefronts/case_myope_-3D.csv").coefficients_um) == 36
