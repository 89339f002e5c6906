"""Make simulated aberrometer exports in wavefronts/exports/ from bundled eyes.

Usage (from the repository root)::

    python wavefronts/make_exports.py [--force]

For each source eye (6.0 mm, 550 nm assumed, OD) it writes three files that ``vrr fit`` reads:

- ``<eye>_slopes.csv`` — a Shack–Hartmann export: the lenslets of a square array (pitch
  ``PITCH_MM``, centred on the pupil) whose whole square lies inside the pupil, each with the
  wavefront slope *averaged over its square* (what a lenslet's spot centroid measures; a 4 × 4
  Gauss–Legendre rule per lenslet, exact for the slope polynomials of these order-7 eyes), plus
  Gaussian noise of ``SLOPE_NOISE_MRAD`` per component.
- ``<eye>_spots.csv`` — the same lenslets as spot displacements: averaged slope × lenslet focal
  length (µm = mrad × mm), with its own noise draw of ``SPOT_NOISE_UM`` per component.
- ``<eye>_map.csv`` — a gridded wavefront map: ``MAP_SAMPLES``² samples ``MAP_SAMPLE_MM`` apart,
  the wavefront at each sample centre inside the pupil plus Gaussian noise of ``MAP_NOISE_UM``,
  NaN outside; row 0 = +y, column 0 = −x.

Every file starts with ``# key: value`` lines: pupil, wavelength, eye, geometry, the noise level,
the seed and the provenance (source eye, research-use note). The noise is seeded, so the files
are reproducible byte for byte.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from vrr.errors import VrrInputError
from vrr.files import atomic_write
from vrr.wavefront.coefficients import read_coefficients
from vrr.wavefront.zernike import wavefront

HERE = Path(__file__).resolve().parent
OUT = HERE / "exports"
SOURCES = ("indiana_60_OD_r00.csv", "case_keratoconus_like.csv")
PUPIL_MM = 6.0
PITCH_MM = 0.4
FOCAL_MM = 6.0
SLOPE_NOISE_MRAD = 0.02
SPOT_NOISE_UM = 0.12  # = 0.02 mrad × 6 mm, an independent draw
MAP_SAMPLE_MM = 0.1
MAP_SAMPLES = 64
MAP_NOISE_UM = 0.005
SEED = 20240604
GAUSS_POINTS = 4


def lenslet_centres(pupil_mm=PUPIL_MM, pitch_mm=PITCH_MM):
    """(x, y) mm of the lenslets, centred on the pupil, whose whole square lies inside it."""
    half = pupil_mm / 2.0
    n = int(np.ceil(half / pitch_mm)) + 1
    c = (np.arange(-n, n) + 0.5) * pitch_mm
    X, Y = np.meshgrid(c, c)
    inside = np.hypot(np.abs(X) + pitch_mm / 2, np.abs(Y) + pitch_mm / 2) <= half + 1e-12
    # rows ordered top to bottom, left to right (as an instrument lists them)
    order = np.lexsort((X[inside], -Y[inside]))
    return X[inside][order], Y[inside][order]


def lenslet_slopes(coefficients_um, x_mm, y_mm, *, pupil_mm=PUPIL_MM, pitch_mm=PITCH_MM,
                   points=GAUSS_POINTS):
    """Slopes (mrad) averaged over each lenslet square: Gauss–Legendre, ``points``² nodes.

    The rule is exact for slope polynomials of degree ≤ 2·points − 1 per axis.
    """
    r = pupil_mm / 2.0
    t, w = np.polynomial.legendre.leggauss(points)
    t = t * pitch_mm / 2.0
    w = w / 2.0  # weights of the mean over [−1, 1]
    sx = np.zeros(x_mm.size)
    sy = np.zeros(x_mm.size)
    for ti, wi in zip(t, w, strict=True):
        for tk, wk in zip(t, w, strict=True):
            _, dx, dy = wavefront(coefficients_um, (x_mm + ti) / r, (y_mm + tk) / r,
                                  derivatives=True)
            sx += wi * wk * dx / r
            sy += wi * wk * dy / r
    return sx, sy


def _header(lines, items):
    for key, value in items:
        lines.append(f"# {key}: {value}")


def _write(path, text, force):
    atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"), force=force)
    print(f"wrote {path.relative_to(HERE.parent)}")


def build(force=False):
    rng = np.random.default_rng(SEED)
    OUT.mkdir(exist_ok=True)
    for name in SOURCES:
        rec = read_coefficients(HERE / name)
        if rec.pupil_mm != PUPIL_MM:
            raise VrrInputError(f"{name}: expected a {PUPIL_MM:g} mm eye; got {rec.pupil_mm}")
        c = rec.coefficients_um
        stem = Path(name).stem
        x, y = lenslet_centres()
        origin = (f"simulated by wavefronts/make_exports.py from wavefronts/{name} "
                  f"({rec.meta.get('provenance', 'bundled eye')})")
        common = [("pupil_diameter_mm", f"{PUPIL_MM:g}"),
                  ("wavelength_nm", f"{rec.wavelength_nm:g}"), ("eye", rec.side or "OD")]
        lenslets = ("lenslets", f"{x.size} (every lenslet whose square lies inside the pupil)")

        sx, sy = lenslet_slopes(c, x, y)
        noise = rng.normal(0.0, SLOPE_NOISE_MRAD, (x.size, 2))
        lines = []
        _header(lines, [*common, ("lenslet_pitch_mm", f"{PITCH_MM:g}"),
                        ("lenslet_focal_mm", f"{FOCAL_MM:g}"),
                        lenslets,
                        ("lenslet_average", f"slopes averaged over each lenslet square "
                                            f"({GAUSS_POINTS}x{GAUSS_POINTS} Gauss-Legendre)"),
                        ("noise_mrad", f"{SLOPE_NOISE_MRAD:g} (Gaussian, per component)"),
                        ("seed", str(SEED)), ("provenance", origin)])
        lines.append("x_mm,y_mm,dwdx_mrad,dwdy_mrad")
        lines += [f"{a:.4f},{b:.4f},{p:.6f},{q:.6f}"
                  for a, b, p, q in zip(x, y, sx + noise[:, 0], sy + noise[:, 1], strict=True)]
        _write(OUT / f"{stem}_slopes.csv", "\n".join(lines) + "\n", force)

        noise = rng.normal(0.0, SPOT_NOISE_UM, (x.size, 2))
        lines = []
        _header(lines, [*common, ("lenslet_pitch_mm", f"{PITCH_MM:g}"),
                        ("lenslet_focal_mm", f"{FOCAL_MM:g}"),
                        lenslets,
                        ("lenslet_average", f"spot displacement = slope averaged over each lenslet "
                                            f"square ({GAUSS_POINTS}x{GAUSS_POINTS} "
                                            f"Gauss-Legendre) x lenslet_focal_mm"),
                        ("noise_um", f"{SPOT_NOISE_UM:g} (Gaussian, per component)"),
                        ("seed", str(SEED)), ("provenance", origin)])
        lines.append("x_mm,y_mm,dx_um,dy_um")
        lines += [f"{a:.4f},{b:.4f},{p:.5f},{q:.5f}"
                  for a, b, p, q in zip(x, y, sx * FOCAL_MM + noise[:, 0],
                                        sy * FOCAL_MM + noise[:, 1], strict=True)]
        _write(OUT / f"{stem}_spots.csv", "\n".join(lines) + "\n", force)

        g = (np.arange(MAP_SAMPLES) - (MAP_SAMPLES - 1) / 2.0) * MAP_SAMPLE_MM
        X, Y = np.meshgrid(g, -g)  # row 0 = +y, column 0 = −x
        r = PUPIL_MM / 2.0
        W = wavefront(c, X / r, Y / r) + rng.normal(0.0, MAP_NOISE_UM, X.shape)
        W[np.hypot(X, Y) > r] = np.nan
        lines = []
        _header(lines, [*common, ("sample_mm", f"{MAP_SAMPLE_MM:g}"), ("units", "um"),
                        ("grid", f"{MAP_SAMPLES}x{MAP_SAMPLES}, row 0 = +y, column 0 = -x, NaN "
                                 "outside the pupil; wavefront at each sample centre"),
                        ("noise_um", f"{MAP_NOISE_UM:g} (Gaussian, per sample)"),
                        ("seed", str(SEED)), ("provenance", origin)])
        lines += [",".join("nan" if np.isnan(v) else f"{v:.5f}" for v in row) for row in W]
        _write(OUT / f"{stem}_map.csv", "\n".join(lines) + "\n", force)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--force", action="store_true", help="replace existing files")
    args = p.parse_args(argv)
    try:
        build(force=args.force)
    except VrrInputError as exc:
        print(f"make_exports: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
