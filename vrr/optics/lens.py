"""Lens prescriptions: the surface table of a real lens, its reader and its paraxial optics.

A lens is a list of refracting surfaces from the object (scene) side to the film, as lens-design
tables are written: each surface's radius of curvature (mm, signed), the axial thickness to the
next surface (mm), the refractive index of the medium behind it (towards the film; its d-line
index nd, and optionally its Abbe number Vd) and its clear aperture (diameter, mm); one flat
surface is the aperture stop. The file format and the bundled lenses (a double-Gauss 50 mm and a
fish-eye, with their provenance) are described in ``vrr/optics/data/lenses/README.md``; the sign
and axis conventions in docs/conventions.md ("Lens prescriptions"). Exact rays through a lens:
:mod:`vrr.optics.raytrace`.

Paraxial optics here use the y–nu matrix method (Smith, *Modern Optical Engineering*, ch. 3): the
effective focal length, the back focal distance, the entrance pupil and the film distance that
focuses an object plane. They are the first-order oracle the exact trace is tested against.

References
----------
- Smith, W. J. (1992). *Modern Lens Design*. McGraw-Hill (the bundled lenses' source tables).
- Smith, W. J. (2000). *Modern Optical Engineering*, 3rd ed., ch. 3 (paraxial ray trace).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vrr.errors import VrrInputError

#: The bundled lenses: name → file in ``vrr/optics/data/lenses`` (README there: provenance).
LENSES = {
    "double-gauss-50mm": "double_gauss_50mm.lens",
    "fisheye-10mm": "fisheye_10mm.lens",
}

_DATA = Path(__file__).resolve().parent / "data" / "lenses"
_COLUMNS = ("radius_mm", "thickness_mm", "nd", "vd", "aperture_mm")
_REQUIRED = ("radius_mm", "thickness_mm", "nd", "aperture_mm")
_PLANE = {"inf", "infinity", "∞", "plane", "flat"}


@dataclass(frozen=True)
class Surface:
    """One refracting surface (or the stop) of a lens.

    Attributes
    ----------
    radius_mm : float
        Radius of curvature, mm: positive when the centre of curvature lies towards the film
        (+z), negative towards the scene; ``inf`` for a plane (the stop is always one).
    thickness_mm : float
        Axial distance from this vertex to the next one (for the last surface: to the film at
        the design's focus), mm, ≥ 0.
    index : float
        Refractive index (d line, 587.6 nm) of the medium behind the surface, ≥ 1 (1 for air).
    abbe : float or None
        Abbe number Vd of that medium (None: not given, or air). Recorded, not traced: the
        trace is monochromatic at the d line.
    aperture_mm : float
        Clear aperture, diameter, mm: a ray meeting the surface farther than half of it from the
        axis is vignetted.
    stop : bool
        The aperture stop.
    ideal_focal_mm : float or None
        An ideal (paraxial, aberration-free) thin lens of this focal length, mm, in a plane
        surface: a ray's slopes change by −(x, y)/f exactly, so every object point is imaged to
        one point. Not in lens files; :func:`thin_lens` makes one.
    """

    radius_mm: float
    thickness_mm: float
    index: float
    abbe: float | None
    aperture_mm: float
    stop: bool = False
    ideal_focal_mm: float | None = None

    @property
    def curvature(self) -> float:
        """1/radius, 1/mm (0 for a plane)."""
        return 0.0 if math.isinf(self.radius_mm) else 1.0 / self.radius_mm

    def power(self, index_before: float) -> float:
        """Paraxial power, 1/mm: (n′ − n)/R, or 1/f of an ideal lens."""
        if self.ideal_focal_mm is not None:
            return 1.0 / self.ideal_focal_mm
        return (self.index - index_before) * self.curvature


@dataclass(frozen=True)
class Lens:
    """A sequential lens: surfaces from the scene side to the film (docs/conventions.md).

    Coordinates: the optical axis is z, light travels +z from the scene to the film, the first
    vertex is at z = 0. Object space (before the first surface) and image space are air.

    Attributes
    ----------
    surfaces : tuple of Surface
    name, source : str
        What it is and where the prescription comes from.
    published_focal_length_mm : float or None
        The effective focal length the source states, mm (a check on the table).
    """

    surfaces: tuple[Surface, ...]
    name: str = ""
    source: str = ""
    published_focal_length_mm: float | None = None
    path: str = field(default="", compare=False)

    def __post_init__(self):
        if len(self.surfaces) < 1:
            raise VrrInputError("`surfaces` must hold at least one surface")
        if sum(s.stop for s in self.surfaces) > 1:
            raise VrrInputError("a lens has one aperture stop; several surfaces are marked "
                                "`stop`")

    @property
    def vertices_mm(self) -> np.ndarray:
        """z of each vertex, mm (the first at 0)."""
        t = [s.thickness_mm for s in self.surfaces[:-1]]
        return np.concatenate([[0.0], np.cumsum(t)])

    @property
    def length_mm(self) -> float:
        """First vertex to last vertex, mm."""
        return float(self.vertices_mm[-1])

    @property
    def indices_before(self) -> np.ndarray:
        """Refractive index in front of each surface (object space: 1)."""
        return np.array([1.0] + [s.index for s in self.surfaces[:-1]])

    @property
    def stop_index(self) -> int:
        """Index of the aperture stop; without a marked stop, the surface that limits an on-axis
        bundle from infinity (the paraxial marginal ray's narrowest fit)."""
        for i, s in enumerate(self.surfaces):
            if s.stop:
                return i
        heights = np.abs(self._paraxial_heights(1.0, 0.0))
        return int(np.argmax(heights / np.array([s.aperture_mm / 2 for s in self.surfaces])))

    # --- paraxial optics (y–nu) -----------------------------------------------------------

    def _paraxial_heights(self, y, nu, start=0):
        """Heights (mm) at each surface from ``start`` on, for a paraxial ray (y, n·u) at
        the vertex of surface ``start`` (before refraction there)."""
        n_before = self.indices_before
        out = []
        for i in range(start, len(self.surfaces)):
            s = self.surfaces[i]
            out.append(y)
            nu = nu - y * s.power(n_before[i])
            if i < len(self.surfaces) - 1:
                y = y + s.thickness_mm * nu / s.index
        return np.array(out)

    def system_matrix(self) -> np.ndarray:
        """The paraxial matrix from the first vertex to the last, acting on (y mm, n·u)."""
        m = np.eye(2)
        n_before = self.indices_before
        for i, s in enumerate(self.surfaces):
            m = np.array([[1.0, 0.0], [-s.power(n_before[i]), 1.0]]) @ m
            if i < len(self.surfaces) - 1:
                m = np.array([[1.0, s.thickness_mm / s.index], [0.0, 1.0]]) @ m
        return m

    @property
    def focal_length_mm(self) -> float:
        """Effective (paraxial) focal length, mm: −1/C of the system matrix."""
        c = self.system_matrix()[1, 0]
        if c == 0:
            raise VrrInputError(f"lens {self.name or self.path!r} is afocal (no power): it "
                                "forms no image on a film")
        return -1.0 / c

    @property
    def back_focal_distance_mm(self) -> float:
        """Last vertex to the paraxial focus of an object at infinity, mm."""
        (a, _), (c, _) = self.system_matrix()
        return -a / c

    def entrance_pupil(self) -> tuple[float, float]:
        """The paraxial image of the stop seen from the scene: (z of its centre, diameter), mm.

        z is relative to the first vertex (negative: in front of it). A ray aimed from object
        space at a point of the entrance pupil passes the corresponding point of the stop.
        """
        k = self.stop_index
        stop_z = self.vertices_mm[k]
        if k == 0:
            return float(stop_z), float(self.surfaces[0].aperture_mm)
        # An object-space ray (y0, u0) at z = 0 reaches the stop at height a·y0 + b·u0. The
        # chief ray (height 0 there) crosses the axis in object space at z = b/a; a ray parallel
        # to the axis shows the pupil's magnification a.
        a, b = self.system_matrix_to(stop_z)[0]
        z_pupil = b / a
        diameter = self.surfaces[k].aperture_mm / abs(a)
        return float(z_pupil), float(diameter)

    def exit_pupil(self) -> tuple[float, float]:
        """The paraxial image of the stop seen from the film: (z of its centre, diameter), mm,
        in lens coordinates. A ray from the film aimed at a point of the exit pupil passes the
        corresponding point of the stop."""
        k = self.stop_index
        z = self.vertices_mm
        n_before = self.indices_before
        m = np.eye(2)  # from just after the stop (in its medium) to just after the last vertex
        for i in range(k + 1, len(self.surfaces)):
            m = np.array([[1.0, (z[i] - z[i - 1]) / n_before[i]], [0.0, 1.0]]) @ m
            m = np.array([[1.0, 0.0], [-self.surfaces[i].power(n_before[i]), 1.0]]) @ m
        # the chief ray (height 0 at the stop) crosses the axis at z_last + t; the stop's rim
        # (a ray parallel inside) lands at the magnification a + t·c there
        (a, b), (c, d) = m
        t = -b / d if d != 0 else 0.0
        return float(z[-1] + t), float(self.surfaces[k].aperture_mm * abs(a + t * c))

    def system_matrix_to(self, z_mm: float) -> np.ndarray:
        """Paraxial matrix from the first vertex (object space, (y, u)) to the plane z (mm)
        inside the lens, after refraction at every vertex before it."""
        m = np.eye(2)
        n_before = self.indices_before
        z = 0.0
        for i, s in enumerate(self.surfaces):
            zv = self.vertices_mm[i]
            if zv > z_mm:
                break
            m = np.array([[1.0, (zv - z) / n_before[i]], [0.0, 1.0]]) @ m
            m = np.array([[1.0, 0.0], [-s.power(n_before[i]), 1.0]]) @ m
            z = zv
            last = s.index
        return np.array([[1.0, (z_mm - z) / last], [0.0, 1.0]]) @ m

    def film_distance_mm(self, object_distance_mm: float) -> float:
        """Last vertex to the paraxial image of an axial object ``object_distance_mm`` (mm)
        in front of the first vertex (``inf`` allowed), mm."""
        (a, b), (c, d) = self.system_matrix()
        if math.isinf(object_distance_mm):
            return -a / c
        s = float(object_distance_mm)
        # Object ray: y = s·u at the first vertex (u = 1, from the axial point s in front).
        y, nu = a * s + b, c * s + d
        if nu >= 0:
            raise VrrInputError(f"an object {s:g} mm in front of lens {self.name!r} is inside "
                                "its front focal length: it forms no real image on a film")
        return -y / nu

    @property
    def f_number(self) -> float:
        """Paraxial working f-number at infinity: focal length / entrance pupil diameter."""
        return self.focal_length_mm / self.entrance_pupil()[1]

    def with_stop(self, diameter_mm: float) -> Lens:
        """The same lens stopped down (or opened) to a stop of ``diameter_mm`` (mm)."""
        k = self.stop_index
        s = list(self.surfaces)
        s[k] = Surface(s[k].radius_mm, s[k].thickness_mm, s[k].index, s[k].abbe,
                       float(diameter_mm), True, s[k].ideal_focal_mm)
        return Lens(tuple(s), self.name, self.source, self.published_focal_length_mm,
                    self.path)

    def describe(self) -> str:
        z, d = self.entrance_pupil()
        return (f"lens {self.name or self.path}: {len(self.surfaces)} surfaces, EFL "
                f"{self.focal_length_mm:.3f} mm (paraxial), f/{self.f_number:.2f}, entrance "
                f"pupil {d:.2f} mm at {z:+.2f} mm from the first vertex, length "
                f"{self.length_mm:.2f} mm")


def thin_lens(focal_length_mm, *, aperture_mm) -> Lens:
    """The ideal thin lens of ``focal_length_mm`` (mm), its stop (``aperture_mm``, mm) in its plane.

    One ideal surface (:attr:`Surface.ideal_focal_mm`), aberration-free at every conjugate: the
    thin lens of the thin-lens camera (glass spheres cannot be one: they have spherical
    aberration, and a lens of zero thickness has no edge).
    """
    f = float(focal_length_mm)
    return Lens((Surface(math.inf, 0.0, 1.0, None, float(aperture_mm), True, f),),
                name=f"ideal thin lens f = {f:g} mm", source="ideal (paraxial) lens",
                published_focal_length_mm=f)


def _value(text, path, line, column, *, allow=()):
    t = text.strip()
    if t.lower() in allow:
        return t.lower()
    try:
        v = float(t)
    except ValueError:
        v = float("nan")
    if not math.isfinite(v):
        extra = f" or one of {', '.join(allow)}" if allow else ""
        raise VrrInputError(f"{path}: line {line}: `{column}` must be a number{extra}; "
                            f"got {text.strip()!r}")
    return v


def read_lens(path) -> Lens:
    """Read a lens prescription (format: ``vrr/optics/data/lenses/README.md``).

    ``path`` is a file, or the name of a bundled lens (:data:`LENSES`: ``double-gauss-50mm``,
    ``fisheye-10mm``). Every mistake is one line naming the file, the line and the column.

    Returns
    -------
    Lens
    """
    name = str(path)
    if name in LENSES and not Path(name).exists():
        p = _DATA / LENSES[name]
    else:
        p = Path(name)
    if not p.is_file():
        raise VrrInputError(f"{name}: no such lens file; give a prescription file or one of "
                            f"the bundled lenses ({', '.join(LENSES)})")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise VrrInputError(f"{name}: cannot read the lens file ({exc})") from None
    meta: dict[str, str] = {}
    header = None
    rows = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            m = re.match(r"#\s*([A-Za-z_]+)\s*:\s*(.*)$", line)
            if m and header is None:
                meta[m.group(1).lower()] = m.group(2).strip()
            continue
        cells = [c for c in re.split(r"[,\s;]+", line) if c != ""] if "," not in line else \
            [c.strip() for c in line.split(",")]
        if header is None:
            header = [c.lower() for c in cells]
            unknown = [c for c in header if c not in _COLUMNS]
            missing = [c for c in _REQUIRED if c not in header]
            if unknown or missing:
                what = (f"unknown column(s) {', '.join(unknown)}" if unknown
                        else f"missing column(s) {', '.join(missing)}")
                raise VrrInputError(f"{name}: line {number}: the header has {what}; it must "
                                    f"name the columns {' '.join(_REQUIRED)} (and optionally "
                                    "vd), e.g. `radius_mm thickness_mm nd vd aperture_mm`")
            continue
        if len(cells) != len(header):
            raise VrrInputError(f"{name}: line {number}: {len(cells)} value(s) for "
                                f"{len(header)} columns ({' '.join(header)}); write '-' for an "
                                "empty vd")
        rows.append((number, dict(zip(header, cells, strict=True))))
    if header is None or not rows:
        raise VrrInputError(f"{name}: no surfaces; a lens file has a header line "
                            "(radius_mm thickness_mm nd vd aperture_mm) and one line per surface")
    surfaces = []
    for number, row in rows:
        r = _value(row["radius_mm"], name, number, "radius_mm", allow=_PLANE | {"stop"})
        stop = r == "stop"
        if isinstance(r, str):
            r = math.inf
        elif r == 0:
            raise VrrInputError(f"{name}: line {number}: `radius_mm` 0 is no surface; write "
                                "inf for a plane or stop for the aperture stop")
        t = _value(row["thickness_mm"], name, number, "thickness_mm")
        if t < 0:
            raise VrrInputError(f"{name}: line {number}: `thickness_mm` must be ≥ 0; got {t:g}")
        n = _value(row["nd"], name, number, "nd", allow={"air"})
        n = 1.0 if n == "air" else n
        if not 1.0 <= n <= 4.0:
            raise VrrInputError(f"{name}: line {number}: `nd` must be a refractive index in "
                                f"1–4 (1 or air for air); got {n:g}")
        vd = None
        if "vd" in row:
            v = _value(row["vd"], name, number, "vd", allow={"-", ""})
            vd = None if isinstance(v, str) else v
            if vd is not None and vd <= 0:
                raise VrrInputError(f"{name}: line {number}: `vd` must be a positive Abbe "
                                    f"number or '-'; got {vd:g}")
        a = _value(row["aperture_mm"], name, number, "aperture_mm")
        if a <= 0:
            raise VrrInputError(f"{name}: line {number}: `aperture_mm` (the clear diameter) "
                                f"must be positive; got {a:g}")
        if not math.isinf(r) and abs(r) < a / 2:
            raise VrrInputError(f"{name}: line {number}: a sphere of radius {abs(r):g} mm has "
                                f"no cap {a:g} mm across; check `radius_mm` or `aperture_mm`")
        before = surfaces[-1].index if surfaces else 1.0
        if stop and n != before:
            raise VrrInputError(f"{name}: line {number}: the stop does not change the medium; "
                                "give it the nd of the medium it sits in")
        surfaces.append(Surface(float(r), float(t), float(n), vd, float(a), stop))
    if sum(s.stop for s in surfaces) > 1:
        raise VrrInputError(f"{name}: more than one surface is `stop`; a lens has one aperture "
                            "stop")
    if surfaces[-1].index != 1.0:
        raise VrrInputError(f"{name}: line {rows[-1][0]}: the last surface must leave the light "
                            "in air (nd 1 or air): the film sits in air")
    f = meta.get("focal_length_mm")
    published = None
    if f is not None:
        published = _value(f, name, 0, "focal_length_mm")
    return Lens(tuple(surfaces), name=meta.get("name", p.stem), source=meta.get("source", ""),
                published_focal_length_mm=published, path=str(p))


__all__ = ["Surface", "Lens", "LENSES", "read_lens", "thin_lens"]
