"""Zernike coefficient files, read and written (long: a reader per format, one record).

Bare lists, multi-eye tables, vrr CSV/JSON and Zemax listings.

Every reader returns a :class:`CoefficientRecord`: OSA/ANSI coefficients (``j`` from 0) in µm,
whatever the file's ordering (ANSI or Noll) and units (µm, nm or waves). Formats are described,
with examples, in ``wavefronts/README.md``. A malformed file raises
:class:`~vrr.errors.VrrInputError` with one line naming the file, the line, the problem and the fix.
"""

from __future__ import annotations

import json
import math
import os
import re
import stat
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from vrr.checks import path as check_path
from vrr.errors import VrrInputError
from vrr.files import atomic_write
from vrr.wavefront.zernike import n_modes, noll_to_ansi_j, order_of

FORMAT = "vrr-eye"
VERSION = 1

#: Accepted spellings of each unit, mapped to the canonical name.
UNITS = {"um": "um", "µm": "um", "μm": "um", "micron": "um", "microns": "um",
         "nm": "nm", "waves": "waves", "wave": "waves"}
ORDERINGS = ("ansi", "noll")
SIDES = ("OD", "OS")
LAYOUTS = ("auto", "rows", "columns")
WAVELENGTH_RANGE_NM = (300.0, 1100.0)

# Header keys with a field of their own; every other ``# key: value`` goes into ``meta``.
_RECORD_KEYS = ("pupil_mm", "wavelength_nm", "eye", "device", "date", "age_years")
_FORMAT_KEYS = ("format", "version", "ordering", "units", "terms")
_KNOWN_KEYS = _RECORD_KEYS + _FORMAT_KEYS
HEADER_RE = re.compile(r"^#\s*([A-Za-z_][A-Za-z0-9_]*)\s*:(.*)$")
_PUPIL_RE = re.compile(r"\bpupil(?:\s+diameter)?\s*(?:[:=]|of)?\s*([0-9]+(?:\.[0-9]*)?)\s*mm\b"
                       r"|\b([0-9]+(?:\.[0-9]*)?)\s*mm\s+pupil\b", re.IGNORECASE)
_KEY_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_MAX_INDEX = 10_000  # radial order ~140: far beyond any aberrometer, small enough to allocate
#: Most coefficients one eye may have, whatever the form (bare list, table, vrr CSV, JSON): the
#: indices stop at ``_MAX_INDEX`` − 1, so a list holds at most ``_MAX_INDEX`` ANSI terms.
MAX_COEFFICIENTS = _MAX_INDEX
_SIDE_RE = re.compile(r"\b(OD|OS)\b")
_ZEMAX_RE = re.compile(r"zernike\s+standard\s+coefficient", re.IGNORECASE)
_ZEMAX_TERM_RE = re.compile(r"^\s*Z\s*(\d+)\s+([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\b")
_ZEMAX_WAVE_RE = re.compile(r"^\s*wavelength\s*:\s*([-+]?\d+\.?\d*(?:[eE][-+]?\d+)?)\s*"
                            r"(µm|μm|um|microns?|nm)?", re.IGNORECASE)

#: Header keys with a meaning; every other ``# key: value`` goes into ``Measurement.meta``.


@dataclass(frozen=True, eq=False)  # __eq__ below compares the arrays
class CoefficientRecord:
    """One eye's Zernike coefficients and what is known about the measurement.

    Attributes
    ----------
    coefficients_um : ndarray, float64, 1-D
        OSA/ANSI coefficients, ``j`` from 0, µm (read-only copy).
    pupil_mm : float or None
        Pupil diameter the coefficients were measured over, mm (> 0).
    wavelength_nm : float or None
        Wavelength the coefficients refer to, nm (300–1100).
    side : {'OD', 'OS'} or None
        Right (OD) or left (OS) eye, as measured (not mirrored).
    device, date : str or None
        Instrument and measurement date, as given.
    age_years : float or None
        Age of the patient, years (≥ 0).
    source : str
        The file the record was read from ("" when built in code).
    meta : dict of str to str
        Any other header keys (``provenance`` among them).
    """

    coefficients_um: np.ndarray
    pupil_mm: float | None
    wavelength_nm: float | None
    side: str | None
    device: str | None = None
    date: str | None = None
    age_years: float | None = None
    source: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        c = np.array(self.coefficients_um, dtype=np.float64)
        if c.ndim != 1 or c.size == 0:
            raise VrrInputError("`coefficients_um` must be a non-empty 1-D array; "
                                f"got shape {c.shape}")
        if not np.all(np.isfinite(c)):
            bad = int(np.flatnonzero(~np.isfinite(c))[0])
            raise VrrInputError(f"`coefficients_um` must be finite; j = {bad} is {c[bad]}")
        c.setflags(write=False)
        object.__setattr__(self, "coefficients_um", c)
        for name in ("pupil_mm", "wavelength_nm", "age_years"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, float(value))
        for name in ("pupil_mm", "wavelength_nm", "age_years"):
            problem = check_field_value(name, getattr(self, name))
            if problem:
                raise VrrInputError(problem)
        if self.side not in (None, *SIDES):
            raise VrrInputError(f"`side` must be 'OD', 'OS' or None; got {self.side!r}")
        object.__setattr__(self, "meta", {str(k): str(v) for k, v in self.meta.items()})

    def __eq__(self, other):
        if not isinstance(other, CoefficientRecord):
            return NotImplemented
        return all(
            np.array_equal(getattr(self, f.name), getattr(other, f.name))
            if f.name == "coefficients_um" else getattr(self, f.name) == getattr(other, f.name)
            for f in fields(self))

    __hash__ = None


def check_field_value(name, value):
    """The problem with a physical value ("pupil_mm must be > 0 mm; got -1"), or None."""
    if value is None:
        return None
    if not math.isfinite(value):
        return f"{name} must be finite; got {value}"
    if name == "pupil_mm" and value <= 0:
        return f"{name} must be > 0 mm; got {value:g}"
    if name == "wavelength_nm":
        lo, hi = WAVELENGTH_RANGE_NM
        if not lo <= value <= hi:
            return (f"{name} must be within {lo:g}–{hi:g} nm; got {value:g}"
                    " (give the wavelength in nm, e.g. 550)")
    if name == "age_years" and value < 0:
        return f"{name} must be ≥ 0; got {value:g}"
    return None


# ---------------------------------------------------------------------------------------------
# Index conversion


def noll_vector_to_ansi(values_by_noll):
    """Reorder {noll_j: value} (Noll from 1) into an ANSI vector (j from 0), absent terms 0.

    The Noll and OSA/ANSI polynomials are the same unit-RMS functions, only reindexed.
    """
    noll = np.array(sorted(values_by_noll), dtype=np.int64)
    ansi = np.atleast_1d(noll_to_ansi_j(noll))
    out = np.zeros(int(ansi.max()) + 1)
    out[ansi] = [values_by_noll[int(j)] for j in noll]
    return out


def _is_order_count(count):
    """True when ``count`` is (n+1)(n+2)/2 for some n ≥ 0 (all terms up to a radial order)."""
    return n_modes(order_of(count)) == count


# ---------------------------------------------------------------------------------------------
# Reading


def read_coefficients(path, *, eye_index: int | None = None, layout: str = "auto"
                      ) -> CoefficientRecord:
    """Read one eye's Zernike coefficients from a file.

    Parameters
    ----------
    path : path-like
        A bare list (one value per line, OSA j from 0, µm), a multi-eye table (one column or one
        row per eye, µm), a vrr self-describing CSV (``# key: value`` header) or a vrr JSON file.
    eye_index : int, optional
        Which eye of a multi-eye table (0-based, in the file's own layout). Required when the
        file holds several eyes; for a single-eye file only 0 is valid.
    layout : {'auto', 'rows', 'columns'}
        How a multi-eye table is laid out: 'rows' = one row per eye (columns = j), 'columns' =
        one column per eye (rows = j). 'auto' decides from the shape (a complete Zernike order
        count along exactly one axis), else from the delimiter (comma → rows, tab/space →
        columns). Only plain tables have a layout.

    Returns
    -------
    CoefficientRecord
        Coefficients in µm, OSA/ANSI order; ``pupil_mm``, ``wavelength_nm`` and ``side`` as the
        file states them (None when it does not).

    Raises
    ------
    VrrInputError
        Missing, empty, binary or malformed file; bad header value; bad ``eye_index``.
    """
    if layout not in LAYOUTS:
        raise VrrInputError(f"`layout` must be one of {', '.join(map(repr, LAYOUTS))}; "
                            f"got {layout!r}")
    if eye_index is not None and (isinstance(eye_index, bool) or not isinstance(
            eye_index, (int, np.integer))):
        raise VrrInputError(f"--eye-index must be a whole number; got {eye_index!r}")
    path = check_path(path)
    text = _read_text(path)
    if not text.strip():
        raise VrrInputError(f"{path}: file is empty; expected Zernike coefficients "
                            "(see wavefronts/README.md for the formats)")
    if path.suffix.lower() == ".json" or text.lstrip()[:1] in ("{", "["):
        fields_ = _parse_json(path, text)
        kind = "a vrr JSON file"
    else:
        lines = text.splitlines()
        header = _parse_header(path, lines)
        if header:
            if "terms" in header and not text.endswith(("\n", "\r")):  # vrr ends every line
                raise VrrInputError(f"{path}: the last line ({lines[-1].strip()[:30]!r}) has no "
                                    "line end: the file looks cut off; copy or export it again")
            fields_ = _parse_vrr_csv(path, lines, header)
            kind = "a vrr-eye CSV file"
        else:
            return _read_table(path, lines, eye_index=eye_index, layout=layout)
    if layout != "auto":
        raise VrrInputError(f"{path}: --layout applies to plain tables of coefficients; this is "
                            f"{kind} (one eye); leave --layout out")
    _check_single_eye(path, eye_index)
    return CoefficientRecord(source=str(path), **fields_)


def _file_kind(mode):
    """What a non-regular file is, in words ("a named pipe (FIFO)")."""
    for test, name in ((stat.S_ISFIFO, "a named pipe (FIFO)"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "a special file"


def read_regular_file(path, what):
    """The bytes of ``path``, which must be a regular file.

    A named pipe would block until something writes to it and a device (``/dev/zero``) may never
    end, so anything but a regular file is refused without reading it: the file is opened
    non-blocking and checked with ``fstat`` (no race with a file swapped in between). ``what``
    names the file expected ("a coefficient file") in the one-line errors.
    """
    path = Path(path)
    try:
        # O_BINARY: Windows' os.open is text mode otherwise (CRLF folded, Ctrl-Z read as EOF)
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    except FileNotFoundError:
        raise VrrInputError(f"{path}: no such file; check the path") from None
    except IsADirectoryError:
        raise VrrInputError(f"{path}: is a folder; give {what}") from None
    except OSError as exc:
        raise VrrInputError(f"{path}: cannot read ({exc.strerror}); check the file") from None
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise VrrInputError(f"{path}: is a folder; give {what}")
        if not stat.S_ISREG(mode):
            raise VrrInputError(f"{path}: {_file_kind(mode)}, not a regular file; give {what} "
                                "saved on disk (vrr does not read pipes or devices)")
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        chunks = []
        while True:
            chunk = os.read(fd, 1 << 20)
            if not chunk:
                break
            chunks.append(chunk)
        return b"".join(chunks)
    except IsADirectoryError:
        raise VrrInputError(f"{path}: is a folder; give {what}") from None
    except OSError as exc:
        raise VrrInputError(f"{path}: cannot read ({exc.strerror}); check the file") from None
    finally:
        os.close(fd)


def _read_text(path):
    data = read_regular_file(path, "a coefficient file")
    nul = data.find(b"\0")
    if nul >= 0:
        raise VrrInputError(f"{path}: binary file (NUL byte at offset {nul}); expected a text file "
                            "of Zernike coefficients")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise VrrInputError(f"{path}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset "
                            f"{exc.start}); expected a text file of Zernike coefficients, "
                            "saved as UTF-8") from None


def _where(path, lineno):
    return f"{path}, line {lineno}" if lineno else f"{path}"


def _check_single_eye(path, eye_index):
    if eye_index not in (None, 0):
        raise VrrInputError(f"{path}: --eye-index {eye_index} is out of range; the file holds "
                            "1 eye (valid: 0)")


def _as_number(path, lineno, key, text):
    """Parse a header number; the error names the key and the line."""
    try:
        value = float(text)
    except ValueError:
        raise VrrInputError(f"{_where(path, lineno)}: {key} must be a number; got {text!r}"
                            ) from None
    problem = check_field_value(key, value)
    if problem:
        raise VrrInputError(f"{_where(path, lineno)}: {problem}")
    return value


def _choice(path, lineno, key, text, mapping):
    value = mapping.get(text.strip().lower())
    if value is None:
        raise VrrInputError(f"{_where(path, lineno)}: unknown {key} {text!r}; use one of "
                            f"{', '.join(sorted(set(mapping.values())))}")
    return value


def _decode_fields(path, raw, lines_of):
    """Turn raw header values (strings, or JSON values) into CoefficientRecord fields.

    ``raw`` maps lower-case keys to values; ``lines_of`` maps keys to line numbers (or None).
    Returns (record fields without coefficients, ordering, units).
    """
    def at(key):
        return lines_of.get(key)

    fmt = raw.get("format")
    if fmt is not None and str(fmt).strip().lower() != FORMAT:
        raise VrrInputError(f"{_where(path, at('format'))}: unknown format {fmt!r}; this reader "
                            f"knows {FORMAT!r}")
    version = raw.get("version")
    if version is not None and str(version).strip() not in (str(VERSION), f"{VERSION}.0"):
        raise VrrInputError(f"{_where(path, at('version'))}: unsupported version {version!r}; "
                            f"this reader knows version {VERSION}")
    ordering = _choice(path, at("ordering"), "ordering", str(raw.get("ordering") or "ansi"),
                       {o: o for o in ORDERINGS})
    units = _choice(path, at("units"), "units", str(raw.get("units") or "um"), UNITS)
    out = {}
    for key in ("pupil_mm", "wavelength_nm", "age_years"):
        value = raw.get(key)
        if value is None or value == "":
            out[key] = None
        elif isinstance(value, bool) or not isinstance(value, (int, float, str)):
            raise VrrInputError(f"{_where(path, at(key))}: {key} must be a number; got {value!r}")
        else:
            out[key] = _as_number(path, at(key), key, str(value).strip())
    eye = raw.get("eye")
    out["side"] = (None if eye is None or eye == "" else
                   _choice(path, at("eye"), "eye", str(eye), {"od": "OD", "os": "OS"}))
    for key in ("device", "date"):
        value = raw.get(key)
        out[key] = None if value is None or value == "" else str(value)
    out["meta"] = {k: v if isinstance(v, str) else json.dumps(v)
                   for k, v in raw.items() if k not in _KNOWN_KEYS}
    return out, ordering, units


def _to_um(path, values, units, wavelength_nm, line):
    if units == "nm":
        return values / 1000.0
    if units == "waves":
        if wavelength_nm is None:
            raise VrrInputError(f"{_where(path, line)}: units are waves but no wavelength_nm is "
                                "given; add 'wavelength_nm' (the measurement wavelength, nm)")
        return values * (wavelength_nm / 1000.0)
    return values


def _parse_header(path, lines):
    """``# key: value`` lines of a vrr-eye CSV: {key: (value, lineno)}; {} for other files.

    A file is a vrr-eye CSV when its comments name the format or any of the known keys.
    """
    pairs = []
    for lineno, line in enumerate(lines, 1):
        match = HEADER_RE.match(line.strip())
        if match:
            pairs.append((match.group(1).lower(), match.group(2).strip(), lineno))
    if not any(key in _KNOWN_KEYS for key, _, _ in pairs):
        return {}
    header = {}
    for key, value, lineno in pairs:
        if key in header:
            raise VrrInputError(f"{path}, line {lineno}: {key} is given twice (first on line "
                                f"{header[key][1]}); keep one")
        header[key] = (value, lineno)
    return header


def _parse_vrr_csv(path, lines, header):
    raw = {key: value for key, (value, _) in header.items()}
    lines_of = {key: lineno for key, (_, lineno) in header.items()}
    record, ordering, units = _decode_fields(path, raw, lines_of)
    first = 0 if ordering == "ansi" else 1
    values, shape, first_line = {}, None, None
    for lineno, row in _data_rows(path, lines):
        if len(row) > 2:
            raise VrrInputError(f"{path}, line {lineno}: {len(row)} values; a vrr-eye file holds "
                                "one value per line or 'index,value' pairs")
        if shape is None:
            shape, first_line = len(row), lineno
        elif len(row) != shape:
            raise VrrInputError(f"{path}, line {lineno}: {len(row)} value(s), but line "
                                f"{first_line} has {shape}; use one value per line or "
                                "'index,value' on every line")
        if len(row) == 1:
            index = first + len(values)
            if index >= _MAX_INDEX:
                _check_count(path, sum(1 for _ in _data_rows(path, lines)), first,
                             "one value per line")
        else:
            index = _as_index(path, lineno, row[0], first, ordering)
            if index in values:
                raise VrrInputError(f"{path}, line {lineno}: index {index} is given twice; "
                                    "keep one")
        values[index] = row[-1]
    if not values:
        raise VrrInputError(f"{path}: no coefficients after the header; add one value per line "
                            "(see wavefronts/README.md)")
    terms = raw.get("terms")  # vrr's writer states how many lines follow: a cut file is caught
    if terms is not None and str(terms).strip() != str(len(values)):
        raise VrrInputError(f"{_where(path, lines_of.get('terms'))}: the header says terms: "
                            f"{str(terms).strip()}, the file holds {len(values)}: it looks cut "
                            "off; copy or export it again")
    if ordering == "noll":
        coeffs = noll_vector_to_ansi(values)
    else:
        coeffs = np.zeros(max(values) + 1)
        coeffs[list(values)] = list(values.values())
    record["coefficients_um"] = _to_um(path, coeffs, units, record["wavelength_nm"],
                                       lines_of.get("units"))
    return record


def _check_count(path, count, first, form):
    """Refuse more coefficients than the indexed form allows (indices stop at _MAX_INDEX − 1)."""
    most = _MAX_INDEX - first
    if count > most:
        raise VrrInputError(f"{path}: {count} coefficients ({form}), more than the cap of {most} "
                            f"(indices {first}..{_MAX_INDEX - 1}, radial order ~140, far beyond "
                            "any aberrometer); keep the leading terms")


def _as_index(path, lineno, value, first, ordering):
    if value != int(value) or not first <= value < _MAX_INDEX:
        raise VrrInputError(f"{path}, line {lineno}: index {value:g} is not a whole number in "
                            f"{first}..{_MAX_INDEX - 1} ({ordering.upper()} indices start at "
                            f"{first})")
    return int(value)


def _split(line):
    if "," in line:
        return [t.strip() for t in line.split(",")]
    return line.split()


def _data_rows(path, lines):
    """Yield (lineno, row of floats) for every data line; comments and blanks skipped.

    A file with no numbers at all is reported as prose; the first word among numbers by its
    line and text.
    """
    rows = []
    bad = None
    for lineno, line in enumerate(lines, 1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        values = []
        for col, token in enumerate(_split(stripped), 1):
            if token == "":
                raise VrrInputError(f"{path}, line {lineno}: empty field (column {col}); remove "
                                    "the stray delimiter")
            try:
                value = float(token)
            except ValueError:
                bad = bad or (lineno, token)
                values = None
                break
            if not math.isfinite(value):
                raise VrrInputError(f"{path}, line {lineno}: value {token!r} is not finite; "
                                    "every coefficient must be a finite number")
            values.append(value)
        if values is not None:
            rows.append((lineno, values))
    if bad is not None:
        lineno, token = bad
        if not rows:
            shown = lines[lineno - 1].strip()
            shown = shown if len(shown) <= 40 else shown[:37] + "..."
            raise VrrInputError(f"{path}: no numbers found (line {lineno} reads {shown!r}); "
                                "expected Zernike coefficients, one value per line "
                                "(see wavefronts/README.md)")
        raise VrrInputError(f"{path}, line {lineno}: {token!r} is not a number; coefficient "
                            "files hold numbers only (make text a '#' comment)")
    return rows


def _read_table(path, lines, *, eye_index, layout):
    """A bare list or a table of several eyes (µm, OSA j from 0)."""
    rows = _data_rows(path, lines)
    if not rows:
        raise VrrInputError(f"{path}: only comments, no coefficients; add one value per line "
                            "(see wavefronts/README.md)")
    width, first_line = len(rows[0][1]), rows[0][0]
    for lineno, row in rows:
        if len(row) != width:
            raise VrrInputError(f"{path}, line {lineno}: {len(row)} value(s), but line "
                                f"{first_line} has {width}; every row of a table needs the "
                                "same number of values")
    table = np.array([row for _, row in rows], dtype=np.float64)
    n_rows, n_cols = table.shape
    if layout == "auto":
        if n_cols == 1:
            layout = "columns"
        elif n_rows == 1:
            layout = "rows"
        elif _is_order_count(n_rows) != _is_order_count(n_cols):
            layout = "columns" if _is_order_count(n_rows) else "rows"
        else:
            comma = any("," in lines[lineno - 1] for lineno, _ in rows)
            layout = "rows" if comma else "columns"
    eyes = table if layout == "rows" else table.T
    n_eyes = eyes.shape[0]
    per = "row" if layout == "rows" else "column"
    _check_count(path, eyes.shape[1], 0, "one value per line" if n_cols == 1 else
                 f"per eye, one eye per {per}")
    if eye_index is None:
        if n_eyes > 1:
            raise VrrInputError(f"{path}: holds {n_eyes} eyes (one per {per}); choose one with "
                                f"--eye-index 0..{n_eyes - 1}")
        eye_index = 0
    if not 0 <= eye_index < n_eyes:
        raise VrrInputError(f"{path}: --eye-index {eye_index} is out of range; the file holds "
                            f"{n_eyes} eye{'s' if n_eyes > 1 else ''} (one per {per}; valid: "
                            f"{'0' if n_eyes == 1 else f'0..{n_eyes - 1}'})")
    comments = [line.strip().lstrip("#").strip() for line in lines if line.strip().startswith("#")]
    meta = {"comment": " | ".join(c for c in comments if c)} if any(comments) else {}
    if n_eyes > 1:
        meta["eye_index"] = str(eye_index)
    return CoefficientRecord(
        coefficients_um=eyes[eye_index], pupil_mm=_pupil_from_comments(comments),
        wavelength_nm=None, side=_side_from_comments(comments), source=str(path), meta=meta)


def _pupil_from_comments(comments):
    """'pupil 6.0 mm' in free comments (the Indiana files); None when absent or ambiguous."""
    found = {float(m.group(1) or m.group(2)) for c in comments for m in _PUPIL_RE.finditer(c)}
    if len(found) != 1:
        return None
    pupil = found.pop()
    return pupil if pupil > 0 else None


def _side_from_comments(comments):
    """OD or OS named in free comments; None when neither or both appear."""
    found = {m.group(1) for c in comments for m in _SIDE_RE.finditer(c)}
    return found.pop() if len(found) == 1 else None


def _parse_json(path, text):
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise VrrInputError(f"{path}, line {exc.lineno}: invalid JSON ({exc.msg} at column "
                            f"{exc.colno}); fix the syntax") from None
    except RecursionError:
        raise VrrInputError(f"{path}: invalid JSON (nested too deeply); expected a vrr-eye "
                            "object") from None
    if not isinstance(doc, dict):
        raise VrrInputError(f"{path}: JSON must be an object with a 'coefficients' list "
                            f"(vrr-eye format); got a {type(doc).__name__}")
    raw = {str(k).lower(): v for k, v in doc.items()}
    coeffs = raw.pop("coefficients", None)
    record, ordering, units = _decode_fields(path, raw, {})
    if coeffs is None:
        raise VrrInputError(f"{path}: JSON has no 'coefficients'; add a list of numbers "
                            f"({ordering.upper()} order)")
    if not isinstance(coeffs, list) or not coeffs:
        raise VrrInputError(f"{path}: JSON 'coefficients' must be a non-empty list of numbers; "
                            f"got {json.dumps(coeffs)[:40]}")
    for i, value in enumerate(coeffs):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise VrrInputError(f"{path}: JSON coefficients[{i}] is {json.dumps(value)[:40]}, "
                                "not a number; every coefficient must be a number")
        if not math.isfinite(value):
            raise VrrInputError(f"{path}: JSON coefficients[{i}] is {value}, not finite; every "
                                "coefficient must be a finite number")
    _check_count(path, len(coeffs), 0 if ordering == "ansi" else 1, "JSON 'coefficients'")
    values = np.array(coeffs, dtype=np.float64)
    if ordering == "noll":
        values = noll_vector_to_ansi(dict(enumerate(values.tolist(), 1)))
    record["coefficients_um"] = _to_um(path, values, units, record["wavelength_nm"], None)
    return record


# ---------------------------------------------------------------------------------------------
# Writing


def _header_items(record):
    """(key, value) pairs a writer stores, in a fixed order, values as strings or numbers."""
    items = [("format", FORMAT), ("version", VERSION), ("pupil_mm", record.pupil_mm),
             ("wavelength_nm", record.wavelength_nm), ("ordering", "ansi"), ("units", "um"),
             ("terms", len(record.coefficients_um)),
             ("eye", record.side), ("device", record.device), ("date", record.date),
             ("age_years", record.age_years)]
    for key in sorted(record.meta):
        if key.lower() in _KNOWN_KEYS or key.lower() == "coefficients":
            raise VrrInputError(f"meta key {key!r} clashes with a vrr-eye field; rename it")
        if not _KEY_RE.match(key):
            raise VrrInputError(f"meta key {key!r} is not a valid header key; use letters, "
                                "digits and '_'")
        items.append((key, record.meta[key]))
    return [(k, v) for k, v in items if v is not None]


def looks_like_zemax(text: str) -> bool:
    """Whether ``text`` opens as Zemax's "Zernike Standard Coefficient" listing."""
    return bool(_ZEMAX_RE.search(text[:5000]))


def read_zemax_zernike(path, *, pupil_mm=None, wavelength_nm=None) -> CoefficientRecord:
    """Read Zemax's "Listing of Zernike Standard Coefficient Data" (Noll order, waves).

    Lines ``Z   4   0.1234 : …`` give Noll index and coefficient in waves; the ``Wavelength :
    0.5500 µm`` line gives the wavelength. Zemax's Standard Zernikes are Noll's unit-RMS
    polynomials, so the conversion is a reindexing to OSA j and waves × λ to µm; signs and axes
    are taken as listed (Zemax's own conventions). The listing does not state the pupil diameter
    in mm: give ``pupil_mm``.

    Parameters
    ----------
    pupil_mm : float, optional
        Diameter the coefficients are normalised to, mm.
    wavelength_nm : float, optional
        Overrides the listed wavelength, nm.

    Returns
    -------
    CoefficientRecord
        OSA coefficients in µm (terms the listing lacks are 0).
    """
    path = Path(path)
    text = _read_text(path)
    if not looks_like_zemax(text):
        raise VrrInputError(f"{path}: not a Zemax 'Zernike Standard Coefficient' listing")
    values, wl, wl_line = {}, None, None
    for lineno, line in enumerate(text.splitlines(), 1):
        m = _ZEMAX_WAVE_RE.match(line)
        if m and wl is None:
            value = float(m.group(1))
            unit = (m.group(2) or "µm").lower()
            wl, wl_line = (value if unit == "nm" else value * 1000.0), lineno
            continue
        m = _ZEMAX_TERM_RE.match(line)
        if m:
            j = int(m.group(1))
            if j < 1:
                raise VrrInputError(f"{path}, line {lineno}: Noll index {j}; Noll indices start "
                                    "at 1")
            if j in values:
                raise VrrInputError(f"{path}, line {lineno}: Z {j} is given twice; keep one")
            value = float(m.group(2))
            if not math.isfinite(value):
                raise VrrInputError(f"{path}, line {lineno}: Z {j} is not finite")
            values[j] = value
    if not values:
        raise VrrInputError(f"{path}: no 'Z <index> <value>' lines; expected Zemax Zernike "
                            "Standard coefficients")
    if wavelength_nm is not None:
        wl = float(wavelength_nm)
    if wl is None:
        raise VrrInputError(f"{path}: the listing gives no 'Wavelength :' line; pass "
                            "--wavelength-nm (coefficients are in waves)")
    problem = check_field_value("wavelength_nm", wl)
    if problem:
        raise VrrInputError(f"{path}, line {wl_line}: {problem}" if wl_line else problem)
    coeffs = noll_vector_to_ansi(values) * (wl / 1000.0)
    return CoefficientRecord(coefficients_um=coeffs, pupil_mm=pupil_mm, wavelength_nm=wl,
                             side=None, source=str(path),
                             meta={"provenance": f"Zemax Zernike Standard listing {path.name}"})


def write_eye_csv(path, record: CoefficientRecord, *, force: bool = False, inputs=()) -> Path:
    """Write ``record`` as a vrr self-describing CSV (``# key: value`` header, ``j,value`` lines).

    Parameters
    ----------
    path : path-like
        Output file; replaced only with ``force``, never one of ``inputs``; written atomically.
    record : CoefficientRecord
        The eye; coefficients written in µm, ANSI order, at full precision.

    Returns
    -------
    Path
        The file written.
    """
    lines = []
    for key, value in _header_items(record):
        text = repr(value) if isinstance(value, float) else str(value)
        if "\n" in text or "\r" in text:
            raise VrrInputError(f"{path}: {key} must be one line for a CSV header; got {text!r}")
        lines.append(f"# {key}: {text}")
    lines += [f"{j},{float(v)!r}" for j, v in enumerate(record.coefficients_um)]
    content = "\n".join(lines) + "\n"
    return atomic_write(path, lambda tmp: tmp.write_text(content, encoding="utf-8"),
                        force=force, inputs=inputs)


def write_eye_json(path, record: CoefficientRecord, *, force: bool = False, inputs=()) -> Path:
    """Write ``record`` as vrr JSON (µm, ANSI order); same arguments as :func:`write_eye_csv`."""
    doc = dict(_header_items(record))
    doc["coefficients"] = [float(v) for v in record.coefficients_um]
    content = json.dumps(doc, indent=1, ensure_ascii=False) + "\n"
    return atomic_write(path, lambda tmp: tmp.write_text(content, encoding="utf-8"),
                        force=force, inputs=inputs)


_WRITERS = {".csv": write_eye_csv, ".json": write_eye_json}


def write_eye(path, record: CoefficientRecord, **kw) -> Path:
    """Write ``record`` in the format its suffix names (.csv or .json); keywords as the writers."""
    writer = _WRITERS.get(Path(path).suffix.lower())
    if writer is None:
        raise VrrInputError(f"{path}: unknown eye file suffix {Path(path).suffix!r}; use one of "
                            f"{', '.join(_WRITERS)}")
    return writer(path, record, **kw)
