"""Aberrometer measurements (long: three formats share header and unit rules).

Gridded wavefront maps, Shack–Hartmann slopes and spot displacements.

Every reader returns a :class:`Measurement`: sample points in the pupil plane (mm, x to the
examiner's right, y up, as in docs/conventions.md) and either wavefront heights (µm, ``kind='map'``)
or wavefront slopes ∂W/∂x, ∂W/∂y (µm per mm = mrad, ``kind='slopes'``) at those points. Spot
displacements are read as slopes: slope = displacement / lenslet focal length, same sign
(µm / mm = mrad). Formats, with examples, are in ``wavefronts/README.md``.

Gridded maps (bare CSV or ``.npy``, µm, NaN outside the pupil, row 0 = +y, column 0 = −x): the
pupil is the valid samples with any interior holes (NaN regions enclosed by valid samples) counted
in; its centre is that region's centroid and its radius √(count / π) samples, which spans the
pupil diameter unless the sample spacing is given.

A malformed file raises :class:`~vrr.errors.VrrInputError` with one line naming the file, the line
and the problem. Values no eye produces are refused as unit slips (and because the fit's squares
would overflow): a height beyond ``MAX_WAVEFRONT_UM`` = 1e4 µm (10 mm), a slope beyond
``MAX_SLOPE_MRAD`` = 1e3 mrad (1 rad), a position beyond ``MAX_POSITION_MM`` = 1e3 mm; the
readers name the line (or row) and column, a :class:`Measurement` built in code the sample.

A Zemax "Zernike Standard Coefficient" listing is coefficients, not a measurement: it is read by
:func:`vrr.wavefront.coefficients.read_zemax_zernike`.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vrr.errors import VrrInputError
from vrr.wavefront.coefficients import (
    HEADER_RE,
    SIDES,
    check_field_value,
    looks_like_zemax,
    read_regular_file,
)

__all__ = [
    "KINDS",
    "Measurement",
    "detect_kind",
    "read_measurement",
    "read_map",
    "read_slopes",
    "map_to_measurement",
]

#: What ``kind`` may be: 'auto' decides from the content.
KINDS = ("auto", "map", "slopes")

#: Fewest rows and columns of a gridded map: fewer is a list or a table, not a wavefront grid.
MIN_MAP_SIDE = 3

#: Largest wavefront height a map may hold, µm (10 mm). A −20 D eye over an 8 mm pupil has about
#: 160 µm of wavefront and corneal elevation over 8 mm is some 500 µm: anything past 1e4 µm is a
#: unit slip (nm or waves taken as µm, a sensor's fill value), and past ~1e150 the fit's squares
#: overflow.
MAX_WAVEFRONT_UM = 1e4

#: Largest wavefront slope, mrad (1 rad: a 57° ray deviation). A −20 D eye deviates the rays at
#: the edge of an 8 mm pupil by 80 mrad; spot displacements are divided by the focal length first.
MAX_SLOPE_MRAD = 1e3

#: Largest sample position, mm (1 m): pupils are a few mm, sensors a few cm.
MAX_POSITION_MM = 1e3

_NPY_MAGIC = b"\x93NUMPY"
_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_PUPIL_KEYS = ("pupil_diameter_mm", "pupil_mm")
_MAP_KEYS = (*_PUPIL_KEYS, "sample_mm", "wavelength_nm", "eye", "units")
_SLOPE_KEYS = (*_PUPIL_KEYS, "wavelength_nm", "eye", "lenslet_pitch_mm", "lenslet_focal_mm")

#: Map units → factor to µm (waves need the wavelength).
_MAP_UNITS = {"um": 1.0, "µm": 1.0, "μm": 1.0, "micron": 1.0, "microns": 1.0, "nm": 1e-3,
              "waves": None, "wave": None}

#: Slope-table columns: name → (role, {unit: factor to mm, mrad or µm}).
_LENGTH_MM = {"mm": 1.0, "um": 1e-3, "µm": 1e-3, "μm": 1e-3}
_SLOPE_MRAD = {"mrad": 1.0, "urad": 1e-3, "µrad": 1e-3, "μrad": 1e-3, "rad": 1e3}
_SPOT_UM = {"um": 1.0, "µm": 1.0, "μm": 1.0, "nm": 1e-3, "mm": 1e3}
_COLUMNS = {"x": _LENGTH_MM, "y": _LENGTH_MM, "dwdx": _SLOPE_MRAD, "dwdy": _SLOPE_MRAD,
            "dx": _SPOT_UM, "dy": _SPOT_UM}
_CANONICAL = {"x": "x_mm", "y": "y_mm", "dwdx": "dwdx_mrad", "dwdy": "dwdy_mrad", "dx": "dx_um",
              "dy": "dy_um"}


@dataclass(frozen=True, eq=False)
class Measurement:
    """A wavefront measurement: heights or slopes at points of the pupil plane.

    Attributes
    ----------
    kind : {'map', 'slopes'}
        Wavefront heights or wavefront slopes.
    x_mm, y_mm : ndarray, float64, shape (N,)
        Sample points, mm, x to the examiner's right, y up. For a map they are relative to the
        pupil centre (the centroid of the pupil region); for slopes they are as in the file (the
        file's origin is taken as the pupil centre unless the fit is told to find it).
    values : ndarray, float64
        ``kind='map'``: shape (N,), wavefront W in µm. ``kind='slopes'``: shape (N, 2),
        (∂W/∂x, ∂W/∂y) in µm/mm = mrad.
    pupil_mm : float
        Diameter of the pupil the data describe, mm (> 0): the fit's normalisation radius is half
        of it.
    wavelength_nm : float or None
        Measurement wavelength, nm (300–1100), when known.
    side : {'OD', 'OS'} or None
        Right or left eye, as measured.
    spacing_mm : float or None
        Sample spacing (map) or lenslet pitch (slopes), mm, when known or estimable.
    source : str
        The file read ("" when built in code).
    meta : dict of str to str
        Other header keys (``provenance``, noise levels, …) and notes on how the file was read.
    """

    kind: str
    x_mm: np.ndarray
    y_mm: np.ndarray
    values: np.ndarray
    pupil_mm: float
    wavelength_nm: float | None = None
    side: str | None = None
    spacing_mm: float | None = None
    source: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.kind not in ("map", "slopes"):
            raise VrrInputError(f"`kind` must be 'map' or 'slopes'; got {self.kind!r}")
        x = np.array(self.x_mm, dtype=np.float64).ravel()
        y = np.array(self.y_mm, dtype=np.float64).ravel()
        v = np.array(self.values, dtype=np.float64)
        if x.size != y.size or x.size == 0:
            raise VrrInputError(f"`x_mm` and `y_mm` must be non-empty and the same length; got "
                                f"{x.size} and {y.size}")
        want = (x.size,) if self.kind == "map" else (x.size, 2)
        if v.shape != want:
            raise VrrInputError(f"`values` of a {self.kind} must have shape {want}; got {v.shape}")
        for name, arr in (("x_mm", x), ("y_mm", y), ("values", v)):
            if not np.all(np.isfinite(arr)):
                raise VrrInputError(f"`{name}` must be finite (drop the invalid samples)")
            arr.setflags(write=False)
        _check_magnitudes(self.kind, x, y, v, self.source or "measurement")
        object.__setattr__(self, "x_mm", x)
        object.__setattr__(self, "y_mm", y)
        object.__setattr__(self, "values", v)
        for name in ("pupil_mm", "wavelength_nm"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, float(value))
                problem = check_field_value(name, float(value))
                if problem:
                    raise VrrInputError(problem)
        if self.pupil_mm is None:
            raise VrrInputError("`pupil_mm` is required: the pupil diameter the data describe")
        if self.spacing_mm is not None:
            s = float(self.spacing_mm)
            if not (math.isfinite(s) and s > 0):
                raise VrrInputError(f"`spacing_mm` must be > 0 mm; got {self.spacing_mm}")
            object.__setattr__(self, "spacing_mm", s)
        if self.side not in (None, *SIDES):
            raise VrrInputError(f"`side` must be 'OD', 'OS' or None; got {self.side!r}")
        object.__setattr__(self, "meta", {str(k): str(v) for k, v in self.meta.items()})

    @property
    def n_points(self) -> int:
        """Number of sample points (pixels or lenslets)."""
        return int(self.x_mm.size)

    @property
    def n_values(self) -> int:
        """Number of measured values: N for a map, 2N for slopes."""
        return int(self.values.size)


def _check_magnitudes(kind, x, y, v, where):
    """Refuse positions and values no eye produces (see ``MAX_WAVEFRONT_UM``, ``MAX_SLOPE_MRAD``,
    ``MAX_POSITION_MM``), naming the first sample over the bound."""
    for name, arr in (("x_mm", x), ("y_mm", y)):
        over = np.flatnonzero(np.abs(arr) > MAX_POSITION_MM)
        if over.size:
            i = int(over[0])
            raise VrrInputError(f"{where}: sample {i} has {name} = {arr[i]:g} mm, beyond "
                                f"±{MAX_POSITION_MM:g} mm (pupils are a few mm); check the units "
                                "and the sample spacing")
    bound, unit = (MAX_WAVEFRONT_UM, "µm") if kind == "map" else (MAX_SLOPE_MRAD, "mrad")
    over = np.flatnonzero(np.abs(v.reshape(x.size, -1)).max(axis=1) > bound)
    if over.size:
        i = int(over[0])
        value = v[i] if kind == "map" else v[i][np.argmax(np.abs(v[i]))]
        raise VrrInputError(f"{where}: sample {i} at ({x[i]:g}, {y[i]:g}) mm has "
                            f"{'W' if kind == 'map' else 'a slope'} = {value:g} {unit}, beyond "
                            f"±{bound:g} {unit}, which no eye's wavefront reaches; check the units "
                            "and the value")


# ---------------------------------------------------------------------------------------------
# Reading: shared helpers


def _read_bytes(path):
    return read_regular_file(path, "a measurement file")


def _decode(path, data):
    nul = data.find(b"\0")
    if nul >= 0:
        raise VrrInputError(f"{path}: binary file (NUL byte at offset {nul}); expected a text "
                            "measurement file or a .npy wavefront map")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise VrrInputError(f"{path}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset "
                            f"{exc.start}); save the measurement as UTF-8 text") from None
    if not text.strip():
        raise VrrInputError(f"{path}: file is empty; expected a wavefront map or a slope table "
                            "(see wavefronts/README.md)")
    return text


def _load(path):
    """('npy', bytes) or ('text', str) for ``path``, with the one-line errors."""
    path = Path(path)
    data = _read_bytes(path)
    if not data:
        raise VrrInputError(f"{path}: file is empty; expected a wavefront map or a slope table "
                            "(see wavefronts/README.md)")
    if data.startswith(_NPY_MAGIC):
        return "npy", data
    return "text", _decode(path, data)


def _header(path, lines):
    """``# key: value`` lines: {lower-case key: (value, lineno)}; a repeated key is an error."""
    header = {}
    for lineno, line in enumerate(lines, 1):
        match = HEADER_RE.match(line.strip())
        if not match:
            continue
        key, value = match.group(1).lower(), match.group(2).strip()
        if key in header:
            raise VrrInputError(f"{path}, line {lineno}: {key} is given twice (first on line "
                                f"{header[key][1]}); keep one")
        header[key] = (value, lineno)
    if "pupil_mm" in header and "pupil_diameter_mm" in header:
        raise VrrInputError(f"{path}, line {header['pupil_mm'][1]}: both pupil_mm and "
                            "pupil_diameter_mm are given; keep pupil_diameter_mm")
    return header


def _header_number(path, header, key, *, positive=True):
    if key not in header:
        return None
    text, lineno = header[key]
    try:
        value = float(text)
    except ValueError:
        raise VrrInputError(f"{path}, line {lineno}: {key} must be a number; got {text!r}"
                            ) from None
    if not math.isfinite(value) or (positive and value <= 0):
        raise VrrInputError(f"{path}, line {lineno}: {key} must be a finite number > 0; "
                            f"got {text!r}")
    problem = check_field_value("wavelength_nm" if key == "wavelength_nm" else key, value)
    if problem:
        raise VrrInputError(f"{path}, line {lineno}: {problem}")
    return value


def _header_pupil(path, header):
    for key in _PUPIL_KEYS:
        value = _header_number(path, header, key)
        if value is not None:
            return value
    return None


def _header_side(path, header):
    if "eye" not in header:
        return None
    text, lineno = header["eye"]
    side = text.strip().upper()
    if side == "":
        return None
    if side not in SIDES:
        raise VrrInputError(f"{path}, line {lineno}: unknown eye {text!r}; use OD or OS")
    return side


def _meta(header, known, source_kind):
    meta = {k: v for k, (v, _) in header.items() if k not in known}
    meta["read_as"] = source_kind
    return meta


def _data_lines(lines):
    """(lineno, stripped) for every line that is neither blank nor a ``#`` comment."""
    return [(i, s) for i, s in ((i, line.strip()) for i, line in enumerate(lines, 1))
            if s and not s.startswith("#")]


def _split(line):
    """Fields of a line: comma-separated (blanks around them ignored) or blank-separated; the
    double quotes a spreadsheet puts around names are dropped."""
    tokens = [t.strip() for t in line.split(",")] if "," in line else line.split()
    return [t[1:-1].strip() if len(t) >= 2 and t[0] == t[-1] == '"' else t for t in tokens]


def _is_number(token):
    try:
        float(token)
    except ValueError:
        return False
    return True


def _shown(text):
    return text if len(text) <= 40 else text[:37] + "..."


def _no_numbers(path, rows):
    """Prose: not a single value in the file is a number."""
    if rows and not any(_is_number(t) for _, s in rows for t in _split(s)):
        lineno, text = rows[0]
        raise VrrInputError(f"{path}: no numbers found (line {lineno} reads {_shown(text)!r}); "
                            "expected a wavefront map or a slope table (see wavefronts/README.md)")


def _is_column_line(text):
    """A line of column names: every token a name, one of them x, y, dwdx, dwdy, dx or dy
    (with or without a unit), so a line of prose is not taken for one."""
    tokens = _split(text)
    return (len(tokens) >= 2 and all(_NAME_RE.match(t) for t in tokens)
            and any(t.partition("_")[0].lower() in _COLUMNS for t in tokens))


# ---------------------------------------------------------------------------------------------
# Kind detection


def detect_kind(path) -> str:
    """What a measurement file holds, by content: 'map', 'slopes', 'zemax' or 'coefficients'.

    A NumPy ``.npy`` array (by its magic bytes) is a map. A text file naming "Zernike Standard
    Coefficient" is a Zemax listing. A Zernike coefficient file (what ``vrr eye`` reads, not a
    measurement) is 'coefficients': vrr JSON with a ``coefficients`` field, a vrr-eye CSV header
    (``# format: vrr-eye`` or an ``# ordering:`` line, keys no measurement has), one value per
    line (a bare list) or ``index,value`` lines (whole-number, distinct indices). Otherwise the
    first line that is not a ``#`` comment decides: a line of column names (``x_mm,y_mm,…``)
    starts a slope table, numbers start a map (which must then be a 2-D grid).

    Raises
    ------
    VrrInputError
        Missing, empty, binary, non-UTF-8 file, not a regular file, or prose (no line of numbers).
    """
    return _detect(Path(path))[0]


def _detect(path):
    """(kind, why) for ``path``: ``why`` says what marks a coefficient file (else None)."""
    form, content = _load(path)
    if form == "npy":
        return "map", None
    return _kind_of_text(path, content)


def _kind_of_text(path, text):
    if looks_like_zemax(text):
        return "zemax", None
    lines = text.splitlines()
    why = _coefficient_header(path, text, lines)
    if why:
        return "coefficients", why
    rows = _data_lines(lines)
    if not rows:
        raise VrrInputError(f"{path}: only comments, no data; expected a wavefront map or a slope "
                            "table (see wavefronts/README.md)")
    if _is_column_line(rows[0][1]):
        return "slopes", None
    _no_numbers(path, rows)
    why = _coefficient_rows(rows)
    if why:
        return "coefficients", why
    return "map", None


def _coefficient_header(path, text, lines):
    """What marks ``text`` as a vrr coefficient file by its header, or None.

    vrr JSON (an object with ``coefficients``, or ``format: vrr-eye``), or a ``# key: value``
    header with ``format: vrr-eye`` or an ``ordering`` line (ANSI/Noll: only coefficients have
    one). The other vrr-eye keys (``pupil_mm``, ``wavelength_nm``, ``eye``, ``units``) are shared
    with maps and slope tables and decide nothing.
    """
    if text.lstrip()[:1] in ("{", "["):
        try:
            doc = json.loads(text)
        except (ValueError, RecursionError):
            return None
        if isinstance(doc, dict):
            keys = {str(k).lower(): v for k, v in doc.items()}
            if "coefficients" in keys:
                return "vrr JSON with a 'coefficients' field"
            if str(keys.get("format", "")).strip().lower() == "vrr-eye":
                return "vrr JSON, format vrr-eye"
        return None
    for lineno, line in enumerate(lines, 1):
        match = HEADER_RE.match(line.strip())
        if not match:
            continue
        key, value = match.group(1).lower(), match.group(2).strip()
        if key == "format" and value.lower() == "vrr-eye":
            return f"line {lineno}: format: {value}"
        if key == "ordering":
            return f"line {lineno}: ordering: {value}"
    return None


def _coefficient_rows(rows):
    """What marks the data lines as a coefficient list, or None: one value per line, or
    ``index,value`` lines (at least two, distinct whole-number indices ≥ 0)."""
    if len(_split(rows[0][1])) > 2:
        return None  # a map's row (or anything else): not a list
    tokens = [_split(text) for _, text in rows]
    if not all(len(t) == len(tokens[0]) and all(_is_number(v) for v in t) for t in tokens):
        return None
    if len(tokens[0]) == 1:
        return "one value per line: a bare list"
    if len(tokens[0]) == 2 and len(tokens) >= 2:
        index = [float(t[0]) for t in tokens]
        if (all(math.isfinite(i) and i >= 0 and i == int(i) for i in index)
                and len(set(index)) == len(index)):
            return "index,value lines"
    return None


def _coefficient_file(path, why):
    """The one-line refusal of a Zernike coefficient file given as a measurement."""
    return VrrInputError(
        f"{path}: a Zernike coefficient file ({why}), not a measurement; describe it with "
        f"`vrr eye {path} --pupil-mm P` (vrr fit reads wavefront maps, a 2-D grid of several rows "
        "and columns, and slope tables)")


def read_measurement(path, *, kind: str = "auto", pupil_mm=None, sample_mm=None,
                     wavelength_nm=None) -> Measurement:
    """Read a wavefront map or a slope / spot-displacement table.

    Parameters
    ----------
    path : path-like
        The file (formats: ``wavefronts/README.md``).
    kind : {'auto', 'map', 'slopes'}
        What the file holds; 'auto' decides from the content (:func:`detect_kind`). A Zernike
        coefficient file (vrr-eye CSV or JSON, a bare list, ``index,value`` lines) is not a
        measurement and is refused, pointing to ``vrr eye``.
    pupil_mm : float, optional
        Pupil diameter, mm: for a map the diameter the pupil region spans (unless ``sample_mm``
        is also given, then the diameter fitted); for slopes it overrides the header and must not
        exceed it.
    sample_mm : float, optional
        Map sample spacing, mm (maps only).
    wavelength_nm : float, optional
        Measurement wavelength, nm; overrides the header.

    Returns
    -------
    Measurement
    """
    if kind not in KINDS:
        raise VrrInputError(f"`kind` must be one of {', '.join(map(repr, KINDS))}; got {kind!r}")
    path = Path(path)
    auto = kind == "auto"
    if auto:
        kind, why = _detect(path)
        if kind == "coefficients":
            raise _coefficient_file(path, why)
        if kind == "zemax":
            raise VrrInputError(f"{path}: a Zemax Zernike coefficient listing, not a measurement; "
                                "read it with vrr.wavefront.coefficients.read_zemax_zernike")
    if kind == "map":
        m = read_map(path, pupil_mm=pupil_mm, sample_mm=sample_mm, wavelength_nm=wavelength_nm)
        if auto:
            _check_round(path, m)
        return m
    if sample_mm is not None:
        raise VrrInputError(f"{path}: --sample-mm applies to wavefront maps; a slope table gives "
                            "its lenslet positions in mm (leave --sample-mm out)")
    return read_slopes(path, pupil_mm=pupil_mm, wavelength_nm=wavelength_nm)


#: The most a map's valid region may be longer than wide (read with ``kind='auto'``): a pupil is
#: round, while a table of several eyes' coefficients (one column per eye) is long and narrow.
MAX_MAP_ASPECT = 3.0


def _check_round(path, m: Measurement) -> None:
    """Refuse a 'map' whose samples span a long, narrow strip: a coefficient table, not a pupil."""
    wx, wy = float(np.ptp(m.x_mm)), float(np.ptp(m.y_mm))
    if min(wx, wy) > 0 and max(wx, wy) / min(wx, wy) <= MAX_MAP_ASPECT:
        return
    raise VrrInputError(f"{path}: its numbers span {wx:.3g} × {wy:.3g} mm, not a round pupil: it "
                        "looks like a table of Zernike coefficients (one column or row per eye); "
                        "describe an eye with `vrr eye FILE --eye-index K`, or pass --kind map "
                        "if it is a wavefront map")


# ---------------------------------------------------------------------------------------------
# Gridded wavefront maps


def read_map(path, *, pupil_mm=None, sample_mm=None, wavelength_nm=None) -> Measurement:
    """Read a gridded wavefront map (CSV or ``.npy``, µm, NaN outside the pupil).

    Row 0 is the top (+y), column 0 is −x. A CSV map may carry ``# key: value`` lines
    (``pupil_diameter_mm``, ``sample_mm``, ``wavelength_nm``, ``eye``, ``units``: um, nm or waves,
    others kept in ``meta``); the arguments override them. The grid has at least
    ``MIN_MAP_SIDE`` (3) rows and columns; a vrr-eye header (``format: vrr-eye``, ``ordering``)
    marks a coefficient file, which is refused.

    Parameters
    ----------
    path : path-like
    pupil_mm : float, optional
        Diameter, mm, that the pupil region (radius √(count/π) samples) spans; with ``sample_mm``
        also given, the diameter to fit (≤ what the map covers).
    sample_mm : float, optional
        Sample spacing, mm.
    wavelength_nm : float, optional
        Wavelength, nm (needed for maps in waves).

    Returns
    -------
    Measurement
        ``kind='map'``, points relative to the pupil centre.
    """
    path = Path(path)
    form, content = _load(path)
    if form == "npy":
        grid = _npy_grid(path, content)
        header, grid_lines = {}, None
    else:
        lines = content.splitlines()
        why = _coefficient_header(path, content, lines)
        if why:
            raise _coefficient_file(path, why)
        header = _header(path, lines)
        grid, grid_lines = _csv_grid(path, lines)
    units = "um"
    if "units" in header:
        text, lineno = header["units"]
        units = text.strip().lower()
        if units not in _MAP_UNITS:
            raise VrrInputError(f"{path}, line {lineno}: unknown units {text!r}; use um, nm or "
                                "waves")
    # every header number is checked, also those the arguments override
    header_wl = _header_number(path, header, "wavelength_nm")
    header_pupil = _header_pupil(path, header)
    header_sample = _header_number(path, header, "sample_mm")
    side = _header_side(path, header)
    wl = wavelength_nm if wavelength_nm is not None else header_wl
    factor = _MAP_UNITS[units]
    if factor is None:
        if wl is None:
            raise VrrInputError(f"{path}, line {header['units'][1]}: units are waves but no "
                                "wavelength is given; add '# wavelength_nm: …' or pass "
                                "--wavelength-nm")
        factor = wl / 1000.0
    pupil = pupil_mm if pupil_mm is not None else header_pupil
    sample = sample_mm if sample_mm is not None else header_sample
    meta = _meta(header, _MAP_KEYS, "wavefront map")
    _check_map_values(path, grid, factor, units, grid_lines)
    return map_to_measurement(grid * factor, pupil_mm=pupil, sample_mm=sample, wavelength_nm=wl,
                              side=side, source=str(path), meta=meta)


def _check_map_values(path, grid, factor, units, grid_lines):
    """Refuse a height beyond ``MAX_WAVEFRONT_UM`` (after the unit conversion), naming the line
    and column of a CSV (row and column of a .npy) and the value as written."""
    with np.errstate(invalid="ignore", over="ignore"):
        over = np.argwhere(np.abs(grid) * factor > MAX_WAVEFRONT_UM)
    if not over.size:
        return
    r, c = (int(i) for i in over[0])
    where = (f"{path}, line {grid_lines[r]}, column {c + 1}" if grid_lines is not None
             else f"{path}, row {r}, column {c}")
    value = f"{grid[r, c]:g} µm" if factor == 1 else (f"{grid[r, c]:g} {units} = "
                                                      f"{grid[r, c] * factor:g} µm")
    raise VrrInputError(f"{where}: value {value} is beyond ±{MAX_WAVEFRONT_UM:g} µm (10 mm), "
                        "which no eye's wavefront reaches; check the value and the units")


def _npy_grid(path, data):
    import io

    try:
        arr = np.load(io.BytesIO(data), allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise VrrInputError(f"{path}: not a readable NumPy array ({exc}); save the map with "
                            "numpy.save") from None
    if not isinstance(arr, np.ndarray) or arr.ndim != 2 or 0 in arr.shape:
        raise VrrInputError(f"{path}: a wavefront map must be a 2-D array (rows × columns); got "
                            f"shape {getattr(arr, 'shape', None)}")
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise VrrInputError(f"{path}: a wavefront map holds numbers; got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    bad = np.argwhere(np.isinf(arr))
    if bad.size:
        r, c = bad[0]
        raise VrrInputError(f"{path}: value at row {r}, column {c} is infinite; write NaN for "
                            "samples outside the pupil")
    return arr


def _csv_grid(path, lines):
    rows = _data_lines(lines)
    if not rows:
        raise VrrInputError(f"{path}: only comments, no data; expected a wavefront map (rows of "
                            "numbers, NaN outside the pupil)")
    _no_numbers(path, rows)
    grid, linenos, width, first = [], [], None, None
    for lineno, text in rows:
        tokens = _split(text)
        values = []
        for col, token in enumerate(tokens, 1):
            if token == "":
                raise VrrInputError(f"{path}, line {lineno}: empty field (column {col}); write "
                                    "NaN for samples outside the pupil")
            try:
                value = float(token)
            except ValueError:
                hint = (" — this looks like a slope table (use --kind slopes or auto)"
                        if _is_column_line(text) else "")
                raise VrrInputError(f"{path}, line {lineno}: {_shown(token)!r} (column {col}) is "
                                    "not a number; a wavefront map holds numbers only, NaN "
                                    f"outside the pupil{hint}") from None
            if math.isinf(value):
                raise VrrInputError(f"{path}, line {lineno}: value {token!r} (column {col}) is "
                                    "infinite; write NaN for samples outside the pupil")
            values.append(value)
        if width is None:
            width, first = len(values), lineno
        elif len(values) != width:
            raise VrrInputError(f"{path}, line {lineno}: {len(values)} values, but line {first} "
                                f"has {width}; every row of a map needs the same number of values")
        grid.append(values)
        linenos.append(lineno)
    return np.array(grid, dtype=np.float64), linenos


def map_to_measurement(grid, *, pupil_mm=None, sample_mm=None, wavelength_nm=None, side=None,
                       source="", meta=None) -> Measurement:
    """A gridded wavefront map (2-D array, µm, NaN outside the pupil) as a :class:`Measurement`.

    The pupil region is the valid (finite) samples plus any holes they enclose
    (``scipy.ndimage.binary_fill_holes``): a dropout inside the pupil does not move its centre or
    shrink its radius. Centre = that region's centroid; radius R = √(count/π) samples. Spacing s =
    ``sample_mm``, else ``pupil_mm`` / (2R); pupil = ``pupil_mm``, else 2R·s.

    Parameters
    ----------
    grid : array_like, 2-D
        Wavefront, µm; row 0 = +y, column 0 = −x; NaN outside the pupil.
    pupil_mm, sample_mm : float, optional
        At least one is needed (mm).

    Returns
    -------
    Measurement
        Valid samples only, at (x, y) mm relative to the centre.
    """
    from scipy.ndimage import binary_fill_holes

    where = source or "wavefront map"
    arr = np.asarray(grid, dtype=np.float64)
    if arr.ndim != 2 or 0 in arr.shape:
        raise VrrInputError(f"{where}: a wavefront map must be a 2-D array; got shape {arr.shape}")
    if np.any(np.isinf(arr)):
        raise VrrInputError(f"{where}: the map has infinite values; write NaN outside the pupil")
    valid = np.isfinite(arr)
    count = int(valid.sum())
    if count == 0:
        raise VrrInputError(f"{where}: every value is NaN (all {arr.size} samples); a map needs "
                            "the wavefront inside the pupil")
    if min(arr.shape) < MIN_MAP_SIDE:
        raise VrrInputError(f"{where}: a wavefront map needs a 2-D grid, at least "
                            f"{MIN_MAP_SIDE} rows and {MIN_MAP_SIDE} columns; got {arr.shape[0]} "
                            f"× {arr.shape[1]} (a list of Zernike coefficients is read by "
                            "`vrr eye FILE`)")
    region = binary_fill_holes(valid)
    area = int(region.sum())
    rows, cols = np.nonzero(region)
    rc, cc = rows.mean(), cols.mean()
    radius = math.sqrt(area / math.pi)
    for name, value in (("pupil_mm", pupil_mm), ("sample_mm", sample_mm)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise VrrInputError(f"{where}: `{name}` must be > 0 mm; got {value}")
    if sample_mm is None and pupil_mm is None:
        raise VrrInputError(f"{where}: a map does not say its scale; pass --pupil-mm (the pupil "
                            "diameter the valid samples span) or --sample-mm (the spacing)")
    s = float(sample_mm) if sample_mm is not None else float(pupil_mm) / (2.0 * radius)
    covered = 2.0 * radius * s
    pupil = float(pupil_mm) if pupil_mm is not None else covered
    if pupil > covered + 2.0 * s:
        raise VrrInputError(f"{where}: pupil {pupil:g} mm is larger than the map covers "
                            f"({covered:.3g} mm at {s:g} mm per sample); use a pupil ≤ "
                            f"{covered:.3g} mm")
    r, c = np.nonzero(valid)
    meta = dict(meta or {})
    meta.update({"grid_shape": f"{arr.shape[0]}x{arr.shape[1]}",
                 "centre_row_col": f"{rc:.4f},{cc:.4f}", "valid_samples": str(count),
                 "filled_holes": str(area - count)})
    return Measurement(kind="map", x_mm=(c - cc) * s, y_mm=(rc - r) * s, values=arr[valid],
                       pupil_mm=pupil, wavelength_nm=wavelength_nm, side=side, spacing_mm=s,
                       source=source, meta=meta)


# ---------------------------------------------------------------------------------------------
# Shack–Hartmann slopes and spot displacements


def read_slopes(path, *, pupil_mm=None, wavelength_nm=None) -> Measurement:
    """Read a Shack–Hartmann slope table or a spot-displacement table.

    ``# key: value`` header lines (``pupil_diameter_mm`` and ``wavelength_nm`` required —
    ``pupil_mm`` / ``wavelength_nm`` arguments may stand in — optionally ``eye``,
    ``lenslet_pitch_mm``, ``lenslet_focal_mm``), then a line of column names and one row per
    lenslet: ``x_mm,y_mm,dwdx_mrad,dwdy_mrad`` (slopes) or ``x_mm,y_mm,dx_um,dy_um`` (spot
    displacements, which need ``lenslet_focal_mm``). Other units in the names are converted
    (x, y: mm, um; slopes: mrad, urad, rad; spots: um, nm, mm); other columns are ignored.

    Parameters
    ----------
    path : path-like
    pupil_mm : float, optional
        Pupil diameter to fit, mm; overrides the header and must not exceed it.
    wavelength_nm : float, optional
        Overrides the header, nm.

    Returns
    -------
    Measurement
        ``kind='slopes'``, values (∂W/∂x, ∂W/∂y) in mrad, points as in the file (mm).
    """
    path = Path(path)
    form, content = _load(path)
    if form == "npy":
        raise VrrInputError(f"{path}: a NumPy array is a wavefront map, not a slope table (use "
                            "--kind map or auto)")
    lines = content.splitlines()
    header = _header(path, lines)
    rows = _data_lines(lines)
    if not rows:
        raise VrrInputError(f"{path}: only comments, no lenslet rows; expected a column line "
                            "x_mm,y_mm,dwdx_mrad,dwdy_mrad and one row per lenslet")
    col_line, col_text = rows[0]
    if not _is_column_line(col_text):
        _no_numbers(path, rows)
        raise VrrInputError(f"{path}, line {col_line}: no column names; a slope table starts "
                            "with a line naming its columns, x_mm,y_mm,dwdx_mrad,dwdy_mrad (or "
                            "dx_um,dy_um for spot displacements)")
    names = _split(col_text)
    columns = _columns(path, col_line, names)
    spots = "dx" in columns
    focal = _header_number(path, header, "lenslet_focal_mm")
    if spots and focal is None:
        raise VrrInputError(f"{path}: spot displacements need the lenslet focal length; add "
                            "'# lenslet_focal_mm: …' to the header (slope = displacement / focal "
                            "length)")
    data = []
    for lineno, text in rows[1:]:
        tokens = _split(text)
        if len(tokens) != len(names):
            raise VrrInputError(f"{path}, line {lineno}: {len(tokens)} values, but the column "
                                f"line {col_line} names {len(names)}; every lenslet row needs "
                                "one value per column")
        row = []
        for name, token in zip(names, tokens, strict=True):
            if token == "":
                raise VrrInputError(f"{path}, line {lineno}: empty field in column {name}; "
                                    "every lenslet row needs a number in each column")
            try:
                value = float(token)
            except ValueError:
                raise VrrInputError(f"{path}, line {lineno}: {_shown(token)!r} in column {name} "
                                    "is not a number; lenslet rows hold numbers only (make text "
                                    "a '#' comment)") from None
            if not math.isfinite(value):
                raise VrrInputError(f"{path}, line {lineno}: {token!r} in column {name} is not "
                                    "finite; list only valid lenslets (drop this row)")
            row.append(value)
        data.append(row)
    if not data:
        raise VrrInputError(f"{path}: no lenslet rows after the column line {col_line}; add one "
                            "row per lenslet")
    table = np.array(data, dtype=np.float64)

    def col(role):
        index, factor = columns[role]
        return table[:, index] * factor

    x, y = col("x"), col("y")
    if spots:
        values = np.column_stack([col("dx"), col("dy")]) / focal  # µm / mm = mrad
    else:
        values = np.column_stack([col("dwdx"), col("dwdy")])
    roles = ("x", "y", "dx", "dy") if spots else ("x", "y", "dwdx", "dwdy")
    for role, converted, bound, unit in zip(
            roles, (x, y, values[:, 0], values[:, 1]),
            (MAX_POSITION_MM, MAX_POSITION_MM, MAX_SLOPE_MRAD, MAX_SLOPE_MRAD),
            ("mm", "mm", "mrad", "mrad"), strict=True):
        over = np.flatnonzero(np.abs(converted) > bound)
        if over.size:
            i = int(over[0])
            index = columns[role][0]
            what = "position" if unit == "mm" else "slope"
            raise VrrInputError(f"{path}, line {rows[1 + i][0]}: {names[index]} = "
                                f"{table[i, index]:g} is a {what} of {converted[i]:g} {unit}, "
                                f"beyond ±{bound:g} {unit}, which no eye's aberrometer measures; "
                                "check the value and the unit in the column name")
    header_pupil = _header_pupil(path, header)
    if header_pupil is None and pupil_mm is None:
        raise VrrInputError(f"{path}: the header does not give the pupil; add "
                            "'# pupil_diameter_mm: …' or pass --pupil-mm")
    if pupil_mm is not None and header_pupil is not None and pupil_mm > header_pupil * (1 + 1e-9):
        raise VrrInputError(f"{path}: --pupil-mm {pupil_mm:g} is larger than the measured pupil "
                            f"({header_pupil:g} mm in the header); the data do not cover it — use "
                            f"--pupil-mm ≤ {header_pupil:g}")
    header_wl = _header_number(path, header, "wavelength_nm")
    wl = wavelength_nm if wavelength_nm is not None else header_wl
    if wl is None:
        raise VrrInputError(f"{path}: the header does not give the wavelength; add "
                            "'# wavelength_nm: …' or pass --wavelength-nm")
    pitch = _header_number(path, header, "lenslet_pitch_mm")
    meta = _meta(header, _SLOPE_KEYS, "spot displacements" if spots else "slopes")
    if focal is not None:
        meta["lenslet_focal_mm"] = repr(focal)
    if pitch is not None:
        meta["lenslet_pitch_mm"] = repr(pitch)
    return Measurement(kind="slopes", x_mm=x, y_mm=y, values=values,
                       pupil_mm=pupil_mm if pupil_mm is not None else header_pupil,
                       wavelength_nm=wl, side=_header_side(path, header),
                       spacing_mm=pitch if pitch is not None else nearest_spacing_mm(x, y),
                       source=str(path), meta=meta)


def _columns(path, lineno, names):
    """{role: (index, factor to canonical unit)} from the column line; errors name the column."""
    found = {}
    for index, name in enumerate(names):
        base, _, unit = name.partition("_")
        role = base.lower()
        if role not in _COLUMNS:
            continue  # another column (intensity, flags): not used
        units = _COLUMNS[role]
        if not unit:
            raise VrrInputError(f"{path}, line {lineno}: column {name!r} has no unit; name it "
                                f"{_CANONICAL[role]}")
        factor = units.get(unit.lower())
        if factor is None:
            raise VrrInputError(f"{path}, line {lineno}: unknown units {unit!r} in column "
                                f"{name!r}; use one of {', '.join(sorted(units))} (e.g. "
                                f"{_CANONICAL[role]})")
        if role in found:
            raise VrrInputError(f"{path}, line {lineno}: two columns for {role} "
                                f"({names[found[role][0]]!r} and {name!r}); keep one")
        found[role] = (index, factor)
    has_slopes = "dwdx" in found or "dwdy" in found
    has_spots = "dx" in found or "dy" in found
    if has_slopes and has_spots:
        raise VrrInputError(f"{path}, line {lineno}: both slope (dwdx, dwdy) and spot (dx, dy) "
                            "columns; keep one pair")
    need = ["x", "y"] + (["dx", "dy"] if has_spots else ["dwdx", "dwdy"])
    missing = [_CANONICAL[r] for r in need if r not in found]
    if missing:
        plural = "s" if len(missing) > 1 else ""
        raise VrrInputError(f"{path}, line {lineno}: missing column{plural} "
                            f"{', '.join(missing)}; a slope table has x_mm,y_mm,dwdx_mrad,"
                            "dwdy_mrad (or x_mm,y_mm,dx_um,dy_um for spots)")
    return found


def nearest_spacing_mm(x, y):
    """Median nearest-neighbour distance, mm (the lenslet pitch of a regular array); None for
    fewer than 2 distinct points."""
    if x.size < 2:
        return None
    from scipy.spatial import cKDTree

    pts = np.column_stack([x, y])
    d, _ = cKDTree(pts).query(pts, k=2)
    d = d[:, 1]
    d = d[d > 0]
    return float(np.median(d)) if d.size else None


# ---------------------------------------------------------------------------------------------
# Zemax "Zernike Standard Coefficient" listing
